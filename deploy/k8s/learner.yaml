# The learner's host of run crowd1: replay server, learner, evaluator, 2 actors and the bridge
# that accepts the actor hosts (mutual TLS at port 7447). One pod; runs/ on a persistent volume,
# so a restarted pod resumes the run from its checkpoint.
apiVersion: v1
kind: Service
metadata:
  name: throng-learner
  labels: {app: throng, role: learner}
spec:
  selector: {app: throng, role: learner}
  ports:
    - name: link
      port: 7447
      targetPort: 7447
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: throng-learner
  labels: {app: throng, role: learner}
spec:
  serviceName: throng-learner
  replicas: 1
  selector:
    matchLabels: {app: throng, role: learner}
  template:
    metadata:
      labels: {app: throng, role: learner}
    spec:
      # SIGTERM is an orderly stop: actors, then the learner, the replay server, the bridge.
      terminationGracePeriodSeconds: 120
      containers:
        - name: supervisor
          image: throng:0.1.0
          args:
            - run
            - --actors
            - "2"
            - --run-id
            - crowd1
            - --seed
            - "7"
            - --listen
            - tls/0.0.0.0:7447
            - --keys
            - /keys/learner
            - --set
            - run.runs_dir=/runs
          ports:
            - name: link
              containerPort: 7447
          resources:
            requests: {cpu: "4", memory: 8Gi}
          volumeMounts:
            - {name: runs, mountPath: /runs}
            - {name: shm, mountPath: /dev/shm}
            - {name: keys, mountPath: /keys/learner, readOnly: true}
      volumes:
        - name: shm
          emptyDir: {medium: Memory, sizeLimit: 1Gi}
        - name: keys
          secret: {secretName: throng-keys-learner, defaultMode: 0400}
  volumeClaimTemplates:
    - metadata:
        name: runs
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 20Gi}
