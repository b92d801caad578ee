//! The Kubernetes deployment (deploy/k8s/) holds together: every command line in it parses with
//! the supervisor's own parser (a renamed flag fails here), and the learner's Service, the
//! listening port, the actor hosts' endpoint, the run id, the key directories and the keys that
//! keys.sh makes agree.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use clap::Parser;
use serde_yaml::Value;
use throng_supervisor::cli::{ActorsArgs, Cli, Command, KeysArgs, RunArgs};

fn k8s() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/k8s")
}

/// Every document of every manifest, by `kind/name`.
fn manifests() -> HashMap<String, Value> {
    let mut docs = HashMap::new();
    for file in ["learner.yaml", "actors.yaml"] {
        let text = std::fs::read_to_string(k8s().join(file)).expect("a manifest");
        for doc in serde_yaml::Deserializer::from_str(&text) {
            let doc = Value::deserialize(doc).expect("valid YAML");
            let key = format!(
                "{}/{}",
                str_at(&doc, "kind"),
                str_at(&doc["metadata"], "name")
            );
            docs.insert(key, doc);
        }
    }
    docs
}

use serde::Deserialize;

fn str_at<'a>(value: &'a Value, key: &str) -> &'a str {
    value[key]
        .as_str()
        .unwrap_or_else(|| panic!("`{key}` is not a string in {value:?}"))
}

/// The supervisor container of a StatefulSet: its arguments (with `$(POD_INDEX)` as `index`)
/// and its volume mounts (mount path → volume).
fn container(set: &Value, index: u64) -> (Vec<String>, HashMap<String, String>) {
    let spec = &set["spec"]["template"]["spec"];
    let container = &spec["containers"][0];
    let args = container["args"]
        .as_sequence()
        .expect("args")
        .iter()
        .map(|a| {
            let arg = a.as_str().expect("an argument is a string");
            arg.replace("$(POD_INDEX)", &index.to_string())
        })
        .collect();
    let mounts = container["volumeMounts"]
        .as_sequence()
        .expect("volume mounts")
        .iter()
        .map(|m| {
            (
                str_at(m, "mountPath").to_string(),
                str_at(m, "name").to_string(),
            )
        })
        .collect();
    (args, mounts)
}

/// The Secret a volume of the StatefulSet mounts.
fn secret_of(set: &Value, volume: &str) -> Option<String> {
    set["spec"]["template"]["spec"]["volumes"]
        .as_sequence()?
        .iter()
        .find(|v| v["name"].as_str() == Some(volume))
        .and_then(|v| v["secret"]["secretName"].as_str())
        .map(str::to_string)
}

fn parse(args: &[String]) -> Command {
    let argv = std::iter::once("supervisor".to_string()).chain(args.iter().cloned());
    match Cli::try_parse_from(argv) {
        Ok(cli) => cli.command,
        Err(e) => panic!("supervisor {}: {e}", args.join(" ")),
    }
}

/// The `supervisor keys` line of keys.sh, parsed.
fn keys_command() -> Command {
    let script = std::fs::read_to_string(k8s().join("keys.sh")).expect("keys.sh");
    let line = script
        .lines()
        .find(|l| l.contains("\" keys "))
        .expect("keys.sh runs `supervisor keys`");
    let args: Vec<String> = line
        .split_whitespace()
        .skip(1)
        .map(|a| a.replace("\"$out\"", "keys/out"))
        .collect();
    parse(&args)
}

#[test]
fn the_manifests_command_lines_parse_and_agree() {
    let docs = manifests();
    let learner = &docs["StatefulSet/throng-learner"];
    let actors = &docs["StatefulSet/throng-actors"];
    let service = &docs["Service/throng-learner"];
    let Command::Keys(KeysArgs {
        run_id: keys_run,
        actor_hosts,
        actors_per_host,
        learner_actors,
        learner_names,
        ..
    }) = keys_command()
    else {
        panic!("keys.sh does not run `supervisor keys`");
    };

    // The learner's host: its run, its port, its keys.
    let (args, mounts) = container(learner, 0);
    let Command::Run(RunArgs {
        actors: local,
        run_id,
        listen,
        link,
        ..
    }) = parse(&args)
    else {
        panic!("the learner's host does not run `supervisor run`");
    };
    assert_eq!(run_id.as_deref(), Some(keys_run.as_str()), "run ids");
    assert_eq!(
        local, learner_actors,
        "keys.sh's --learner-actors is the learner's --actors"
    );
    let listen = listen.expect("the learner's host listens");
    let port: u64 = listen
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("a port");
    assert!(listen.starts_with("tls/"), "the link speaks TLS: {listen}");
    let service_port = &service["spec"]["ports"][0];
    assert_eq!(service_port["port"].as_u64(), Some(port));
    assert_eq!(service_port["targetPort"].as_u64(), Some(port));
    let keys = link.keys.expect("the learner's host has its keys");
    let volume = &mounts[keys.to_str().expect("utf-8")];
    assert_eq!(
        secret_of(learner, volume).as_deref(),
        Some("throng-keys-learner")
    );

    // Each actor host pod: the learner's Service at that port, its own keys.
    let replicas = actors["spec"]["replicas"].as_u64().expect("replicas");
    assert!(
        replicas <= u64::from(actor_hosts),
        "{replicas} actor pods, keys for {actor_hosts} hosts"
    );
    for index in 0..u64::from(actor_hosts) {
        let (args, mounts) = container(actors, index);
        let Command::Actors(ActorsArgs { connect, link, .. }) = parse(&args) else {
            panic!("actor pod {index} does not run `supervisor actors`");
        };
        let name = str_at(&service["metadata"], "name");
        assert_eq!(connect, format!("tls/{name}:{port}"), "actor pod {index}");
        assert!(
            learner_names.iter().any(|n| n == name),
            "the certificate names {name}"
        );
        let keys = link.keys.expect("an actor pod has its keys");
        assert_eq!(keys, Path::new(&format!("/keys/actors-{index}")));
        let volume = &mounts[keys.to_str().expect("utf-8")];
        assert_eq!(
            secret_of(actors, volume),
            Some(format!("throng-keys-actors-{index}")),
            "actor pod {index}'s keys"
        );
    }
    assert!(actors_per_host > 0);
}
