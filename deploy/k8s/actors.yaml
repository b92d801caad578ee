# The actor hosts of run crowd1: pod k (its ordinal) runs actor host actors-<k> of the run's
# keys, and so actors 2 + 2k and 3 + 2k. Scale with `kubectl scale statefulset throng-actors
# --replicas N` up to the 4 hosts the keys were made for (deploy/k8s/keys.sh). Every pod of one
# StatefulSet has the same volumes, so each holds every actor host's keys (never the learner
# host's): a pod could send as another actor host, though only actors' data. For hosts that
# must not trust each other, give each its own StatefulSet.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: throng-actors
  labels: {app: throng, role: actors}
spec:
  serviceName: throng-actors
  replicas: 2
  # Pods start and stop together: the learner's host accounts for every batch, whatever the order.
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: throng, role: actors}
  template:
    metadata:
      labels: {app: throng, role: actors}
    spec:
      terminationGracePeriodSeconds: 60
      containers:
        - name: supervisor
          image: throng:0.1.0
          env:
            - name: POD_INDEX
              valueFrom:
                fieldRef: {fieldPath: "metadata.labels['apps.kubernetes.io/pod-index']"}
          args:
            - actors
            - --seed
            - "7"
            - --connect
            - tls/throng-learner:7447
            - --keys
            - /keys/actors-$(POD_INDEX)
            - --set
            - run.runs_dir=/runs
          resources:
            requests: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: runs, mountPath: /runs}
            - {name: shm, mountPath: /dev/shm}
            - {name: keys-0, mountPath: /keys/actors-0, readOnly: true}
            - {name: keys-1, mountPath: /keys/actors-1, readOnly: true}
            - {name: keys-2, mountPath: /keys/actors-2, readOnly: true}
            - {name: keys-3, mountPath: /keys/actors-3, readOnly: true}
      volumes:
        - name: runs
          emptyDir: {}
        - name: shm
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - name: keys-0
          secret: {secretName: throng-keys-actors-0, defaultMode: 0400}
        - name: keys-1
          secret: {secretName: throng-keys-actors-1, defaultMode: 0400}
        - name: keys-2
          secret: {secretName: throng-keys-actors-2, defaultMode: 0400}
        - name: keys-3
          secret: {secretName: throng-keys-actors-3, defaultMode: 0400}
