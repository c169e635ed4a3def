//! Tests of `docker-compose.yml`: the file validates with docker-compose,
//! and its structure is what a scalable local cluster needs (a healthy
//! database before the seeker, a healthy seeker before the workers, a
//! worker service with nothing that stops it from scaling, the token from a
//! secret and never written in the file), and the overrides that run it
//! without a registry (`deploy/compose-local.yml`) or on a space from the
//! host (`deploy/compose-space.yml`) change only what they say they do.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::Command;

use seeker_deploy_tests::{
    flag_value, flags, keys, load_yaml, recipe_path, repo_root, require_tool, scalar, scalars,
};
use yaml_rust2::Yaml;

fn compose() -> Yaml {
    let docs = load_yaml("docker-compose.yml").expect("docker-compose.yml loads");
    assert_eq!(docs.len(), 1, "docker-compose.yml holds one document");
    docs.into_iter().next().expect("one document")
}

/// A service's key, looked up in the service itself and then in a mapping
/// merged into it with `<<:` (the YAML parser keeps merge keys as they are).
fn field<'a>(service: &'a Yaml, key: &str) -> &'a Yaml {
    let own = &service[key];
    if own.is_badvalue() {
        &service["<<"][key]
    } else {
        own
    }
}

fn service<'a>(doc: &'a Yaml, name: &str) -> &'a Yaml {
    let svc = &doc["services"][name];
    assert!(svc.as_hash().is_some(), "compose has a `{name}` service");
    svc
}

fn depends_condition(svc: &Yaml, on: &str) -> Option<String> {
    field(svc, "depends_on")[on]["condition"]
        .as_str()
        .map(str::to_owned)
}

fn healthcheck_test(svc: &Yaml) -> Vec<String> {
    let test = &field(svc, "healthcheck")["test"];
    match test {
        Yaml::String(s) => vec![s.clone()],
        other => scalars(other),
    }
}

/// The names of the compose secrets a service mounts (short or long syntax).
fn secrets_of(svc: &Yaml) -> Vec<String> {
    field(svc, "secrets")
        .as_vec()
        .map(|items| {
            items
                .iter()
                .filter_map(|s| scalar(s).or_else(|| s["source"].as_str().map(str::to_owned)))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn postgres_has_a_health_check_and_a_named_volume() {
    let doc = compose();
    let pg = service(&doc, "postgres");
    let test = healthcheck_test(pg);
    assert!(
        test.iter().any(|t| t.contains("pg_isready")),
        "postgres health check runs pg_isready, got {test:?}"
    );
    let named_volumes = keys(&doc["volumes"]);
    let mounts = scalars(field(pg, "volumes"));
    let data_mount = mounts
        .iter()
        .find(|m| m.split(':').nth(1) == Some("/var/lib/postgresql/data"))
        .unwrap_or_else(|| panic!("postgres mounts its data folder, got {mounts:?}"));
    let source = data_mount.split(':').next().unwrap_or_default();
    assert!(
        named_volumes.iter().any(|v| v == source),
        "postgres data lives in a named volume declared under `volumes:` (source {source}, declared {named_volumes:?})"
    );
}

#[test]
fn seeker_waits_for_a_healthy_database_and_checks_its_own_grpc_health() {
    let doc = compose();
    let seeker = service(&doc, "seeker");
    assert_eq!(
        depends_condition(seeker, "postgres").as_deref(),
        Some("service_healthy"),
        "seeker depends_on postgres with condition service_healthy"
    );
    let test = healthcheck_test(seeker);
    assert_eq!(
        test.get(..3),
        Some(&["CMD".to_owned(), "seeker".to_owned(), "health".to_owned()][..]),
        "seeker health check is `seeker health` (gRPC health checking by the image's own binary), got {test:?}"
    );
    assert!(
        !test.iter().any(|t| t.contains("grpc-health-probe")),
        "the Go-built probe is gone from the image, got {test:?}"
    );
    let probe_addr = flag_value(&test, "--addr")
        .unwrap_or_else(|| panic!("the probe names an address, got {test:?}"));
    let args = scalars(field(seeker, "command"));
    let listen = flag_value(&args, "--listen").expect("seeker command has --listen");
    assert_eq!(
        listen, "0.0.0.0:50051",
        "in a container the seeker listens on all addresses"
    );
    assert_eq!(
        probe_addr.rsplit(':').next(),
        listen.rsplit(':').next(),
        "the health probe dials the port the seeker listens on"
    );
}

#[test]
fn seeker_command_uses_only_the_contracted_flags() {
    let doc = compose();
    let args = scalars(field(service(&doc, "seeker"), "command"));
    assert_eq!(
        args.get(..2),
        Some(&["seeker".to_owned(), "start".to_owned()][..])
    );
    let allowed = [
        "--space",
        "--db",
        "--listen",
        "--http",
        "--local-workers",
        "--token-file",
    ];
    for flag in flags(&args) {
        assert!(allowed.contains(&flag), "seeker start has no flag {flag}");
    }
    let db = flag_value(&args, "--db").expect("seeker is given --db");
    assert!(
        db.starts_with("postgres://") && db.contains("@postgres:5432/"),
        "the seeker's job table is the compose postgres service, got {db}"
    );
    assert_eq!(
        flag_value(&args, "--local-workers"),
        Some("0"),
        "the worker service evaluates"
    );
}

#[test]
fn worker_scales_waits_for_a_healthy_seeker_and_dials_it() {
    let doc = compose();
    let worker = service(&doc, "worker");
    assert!(
        field(worker, "container_name").is_badvalue(),
        "worker has no container_name, so --scale can start many"
    );
    assert!(
        field(worker, "ports").is_badvalue(),
        "worker publishes no host port"
    );
    assert_eq!(
        depends_condition(worker, "seeker").as_deref(),
        Some("service_healthy"),
        "worker depends_on seeker with condition service_healthy"
    );
    let args = scalars(field(worker, "command"));
    assert_eq!(args.first().map(String::as_str), Some("worker"));
    let allowed = ["--seeker", "--token-file", "--threads"];
    for flag in flags(&args) {
        assert!(allowed.contains(&flag), "worker has no flag {flag}");
    }
    assert_eq!(flag_value(&args, "--seeker"), Some("http://seeker:50051"));
    assert_eq!(
        field(service(&doc, "seeker"), "image").as_str(),
        field(worker, "image").as_str(),
        "the seeker and the workers run the same image"
    );
}

#[test]
fn token_comes_from_a_compose_secret_file() {
    let doc = compose();
    for name in ["seeker", "worker"] {
        let svc = service(&doc, name);
        let secrets = secrets_of(svc);
        assert!(!secrets.is_empty(), "{name} mounts the token secret");
        for secret in &secrets {
            let declared = &doc["secrets"][secret.as_str()];
            assert!(
                declared["file"].as_str().is_some() || declared["environment"].as_str().is_some(),
                "secret {secret} is read from a file (or the environment), not written inline"
            );
        }
        let args = scalars(field(svc, "command"));
        let token_file = flag_value(&args, "--token-file")
            .unwrap_or_else(|| panic!("{name} is given --token-file"));
        assert!(
            secrets
                .iter()
                .any(|s| token_file == format!("/run/secrets/{s}")),
            "{name} reads its token from a mounted secret, got {token_file}"
        );
    }
}

#[test]
fn no_service_carries_a_literal_token() {
    let doc = compose();
    for name in keys(&doc["services"]) {
        let svc = &doc["services"][name.as_str()];
        // Environment as a mapping or as a list of KEY=VALUE.
        let env = field(svc, "environment");
        let mut pairs: Vec<(String, String)> = Vec::new();
        if let Some(hash) = env.as_hash() {
            for (k, v) in hash {
                pairs.push((scalar(k).unwrap_or_default(), scalar(v).unwrap_or_default()));
            }
        }
        for item in scalars(env) {
            let (k, v) = item.split_once('=').unwrap_or((item.as_str(), ""));
            pairs.push((k.to_owned(), v.to_owned()));
        }
        for (k, v) in pairs {
            if k.to_ascii_uppercase().contains("TOKEN") {
                assert!(
                    v.is_empty() || v.starts_with("${"),
                    "service {name} sets {k} to a literal value"
                );
            }
        }
        let args = scalars(field(svc, "command"));
        assert!(
            flag_value(&args, "--token").is_none(),
            "service {name} passes a token on its command line"
        );
    }
    assert!(
        doc["secrets"]["seeker_token"]["file"].as_str().is_some(),
        "the token secret is a file outside the compose file"
    );
}

#[test]
fn docker_compose_config_validates_the_file() {
    let program = require_tool("docker-compose", "apt-get install -y docker-compose");
    let out = Command::new(program)
        .current_dir(repo_root())
        .arg("-f")
        .arg(recipe_path("docker-compose.yml"))
        .args(["config", "-q"])
        .output()
        .expect("docker-compose runs");
    assert!(
        out.status.success(),
        "docker-compose config -q failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_finished_run_leaves_seeker_and_workers_down() {
    // Both exit 0 when the run is over; only a failure is restarted
    // (`unless-stopped` workers came back to retry a seeker gone for good).
    let doc = compose();
    for name in ["seeker", "worker"] {
        assert_eq!(
            field(service(&doc, name), "restart").as_str(),
            Some("on-failure"),
            "{name} restarts on failure only"
        );
    }
}

/// The keys each service of an override file sets.
fn override_keys(relative: &str) -> Vec<(String, Vec<String>)> {
    let docs = load_yaml(relative).expect("the override loads");
    let doc = &docs[0];
    keys(&doc["services"])
        .into_iter()
        .map(|name| {
            let set = keys(&doc["services"][name.as_str()]);
            (name, set)
        })
        .collect()
}

#[test]
fn overrides_change_only_the_images_and_the_space_mount() {
    // The services' commands, health checks and dependencies stay the
    // compose file's, so the cluster test runs what users run.
    for (service, set) in override_keys("deploy/compose-local.yml") {
        for key in &set {
            assert!(
                ["image", "pull_policy"].contains(&key.as_str()),
                "deploy/compose-local.yml sets {key} of {service}"
            );
        }
    }
    let space = override_keys("deploy/compose-space.yml");
    assert_eq!(
        space,
        vec![("seeker".to_owned(), vec!["volumes".to_owned()])],
        "deploy/compose-space.yml mounts a folder in the seeker only"
    );

    let program = require_tool("docker-compose", "apt-get install -y docker-compose");
    let out = Command::new(program)
        .current_dir(repo_root())
        .env("SEEKER_IMAGE", "seeker-local:test")
        .env("SEEKER_POSTGRES_IMAGE", "seeker-local-postgres:test")
        .env("SEEKER_SPACE_DIR", repo_root().join("examples"))
        .args(["-f", "docker-compose.yml"])
        .args(["-f", "deploy/compose-local.yml"])
        .args(["-f", "deploy/compose-space.yml"])
        .arg("config")
        .output()
        .expect("docker-compose runs");
    assert!(
        out.status.success(),
        "docker-compose config with the overrides failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let merged = String::from_utf8_lossy(&out.stdout);
    for needed in [
        "image: seeker-local:test",
        "image: seeker-local-postgres:test",
        ":/opt/seeker/spaces:ro",
    ] {
        assert!(merged.contains(needed), "the merged file has {needed}");
    }
}
