//! Tests of the Kubernetes manifests in `deploy/k8s/`: they pass the
//! Kubernetes schema validator (kubernetes-validate, strict), and their
//! structure holds what the deployment relies on: gRPC readiness and
//! liveness probes on the seeker, resources on every container, the token
//! Secret mounted by both Deployments where their --token-file points, a
//! worker replica count, a Service that selects the seeker and carries the
//! port the workers dial, and optional extras kept out of the default set.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::Command;

use seeker_deploy_tests::{
    flag_value, keys, load_yaml, recipe_path, require_tool, scalar, scalars,
};
use yaml_rust2::Yaml;

const K8S: &str = "deploy/k8s";
const TOKEN_SECRET: &str = "seeker-token";

/// The files of the default kustomization, as it lists them.
fn kustomization_resources() -> Vec<String> {
    let docs = load_yaml(&format!("{K8S}/kustomization.yaml")).expect("kustomization loads");
    let doc = docs.first().expect("kustomization has a document");
    assert_eq!(doc["kind"].as_str(), Some("Kustomization"));
    scalars(&doc["resources"])
}

/// Every manifest file of the folder, default set and optional extras.
fn all_manifest_files() -> Vec<String> {
    let dir = recipe_path(K8S);
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .expect("deploy/k8s is readable")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".yaml") && n != "kustomization.yaml")
        .collect();
    files.sort();
    files
}

fn objects_in(file: &str) -> Vec<Yaml> {
    load_yaml(&format!("{K8S}/{file}"))
        .unwrap_or_else(|e| panic!("{e}"))
        .into_iter()
        .filter(|d| !d.is_null())
        .collect()
}

fn default_objects() -> Vec<Yaml> {
    kustomization_resources()
        .iter()
        .flat_map(|f| objects_in(f))
        .collect()
}

fn find<'a>(objects: &'a [Yaml], kind: &str, name: &str) -> &'a Yaml {
    objects
        .iter()
        .find(|o| o["kind"].as_str() == Some(kind) && o["metadata"]["name"].as_str() == Some(name))
        .unwrap_or_else(|| panic!("the default manifests hold {kind} {name}"))
}

fn pod_spec(workload: &Yaml) -> &Yaml {
    &workload["spec"]["template"]["spec"]
}

fn containers(workload: &Yaml) -> &[Yaml] {
    pod_spec(workload)["containers"]
        .as_vec()
        .map(Vec::as_slice)
        .unwrap_or(&[])
}

/// The only container of a workload.
fn container(workload: &Yaml) -> &Yaml {
    let all = containers(workload);
    assert_eq!(
        all.len(),
        1,
        "{} has one container",
        workload["metadata"]["name"].as_str().unwrap_or("?")
    );
    &all[0]
}

/// The container's arguments, with `$(VAR)` references left as written.
fn args(container: &Yaml) -> Vec<String> {
    scalars(&container["args"])
}

/// The mount path of the volume that projects the token Secret, if any.
fn token_mount_path(workload: &Yaml) -> Option<String> {
    let volumes = pod_spec(workload)["volumes"].as_vec()?;
    let volume = volumes
        .iter()
        .find(|v| v["secret"]["secretName"].as_str() == Some(TOKEN_SECRET))?;
    let volume_name = volume["name"].as_str()?;
    let mounts = container(workload)["volumeMounts"].as_vec()?;
    mounts
        .iter()
        .find(|m| m["name"].as_str() == Some(volume_name))
        .and_then(|m| m["mountPath"].as_str().map(str::to_owned))
}

#[test]
fn optional_extras_stay_out_of_the_default_kustomization() {
    let resources = kustomization_resources();
    for file in &resources {
        assert!(
            recipe_path(&format!("{K8S}/{file}")).is_file(),
            "{file} exists"
        );
    }
    for extra in ["postgres-trial.yaml", "worker-hpa.yaml"] {
        assert!(
            recipe_path(&format!("{K8S}/{extra}")).is_file(),
            "{extra} exists"
        );
        assert!(
            !resources.iter().any(|r| r == extra),
            "{extra} is not applied by default"
        );
    }
    let objects = default_objects();
    assert!(
        !objects.iter().any(|o| o["kind"].as_str() == Some("Secret")),
        "no Secret (and so no token) is written in the repository"
    );
}

#[test]
fn seeker_probes_readiness_and_liveness_with_seeker_health_on_its_grpc_port() {
    let objects = default_objects();
    let seeker = find(&objects, "Deployment", "seeker");
    assert_eq!(
        seeker["spec"]["replicas"].as_i64(),
        Some(1),
        "one coordinator"
    );
    let c = container(seeker);
    let grpc_port = c["ports"]
        .as_vec()
        .and_then(|ports| ports.iter().find(|p| p["name"].as_str() == Some("grpc")))
        .and_then(|p| p["containerPort"].as_i64())
        .expect("the seeker container names its grpc port");
    assert_eq!(grpc_port, 50051);
    // The same command as the compose health check, which unlike a native
    // gRPC probe also speaks TLS.
    for probe in ["readinessProbe", "livenessProbe"] {
        let command = scalars(&c[probe]["exec"]["command"]);
        assert_eq!(
            command.get(..2),
            Some(&["seeker".to_owned(), "health".to_owned()][..]),
            "{probe} runs `seeker health`, got {command:?}"
        );
        let addr = flag_value(&command, "--addr")
            .unwrap_or_else(|| panic!("{probe} names an address, got {command:?}"));
        assert_eq!(
            addr.rsplit(':').next(),
            Some(grpc_port.to_string().as_str()),
            "{probe} dials the grpc port {grpc_port}"
        );
    }
    let a = args(c);
    assert_eq!(
        a.get(..2),
        Some(&["seeker".to_owned(), "start".to_owned()][..])
    );
    assert_eq!(flag_value(&a, "--listen"), Some("0.0.0.0:50051"));
    assert_eq!(flag_value(&a, "--local-workers"), Some("0"));
}

#[test]
fn every_container_has_cpu_and_memory_requests_and_limits() {
    for file in all_manifest_files() {
        for object in objects_in(&file) {
            let kind = object["kind"].as_str().unwrap_or_default().to_owned();
            if !matches!(kind.as_str(), "Deployment" | "StatefulSet") {
                continue;
            }
            for c in containers(&object) {
                let name = c["name"].as_str().unwrap_or("?");
                for bound in ["requests", "limits"] {
                    for resource in ["cpu", "memory"] {
                        assert!(
                            scalar(&c["resources"][bound][resource]).is_some(),
                            "{file}: container {name} sets resources.{bound}.{resource}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn both_deployments_read_the_token_secret_where_their_token_file_points() {
    let objects = default_objects();
    for name in ["seeker", "seeker-worker"] {
        let workload = find(&objects, "Deployment", name);
        let mount = token_mount_path(workload)
            .unwrap_or_else(|| panic!("{name} mounts the Secret {TOKEN_SECRET}"));
        let a = args(container(workload));
        let token_file = flag_value(&a, "--token-file")
            .unwrap_or_else(|| panic!("{name} is given --token-file"));
        assert_eq!(
            token_file,
            format!("{}/token", mount.trim_end_matches('/')),
            "{name} reads the token from the mounted Secret"
        );
    }
}

#[test]
fn workers_have_a_replica_count_and_dial_the_seeker_service() {
    let objects = default_objects();
    let workers = find(&objects, "Deployment", "seeker-worker");
    let replicas = workers["spec"]["replicas"]
        .as_i64()
        .expect("worker replicas is set");
    assert!(
        replicas >= 1,
        "worker replicas is a positive count, got {replicas}"
    );
    let a = args(container(workers));
    assert_eq!(a.first().map(String::as_str), Some("worker"));
    let url = flag_value(&a, "--seeker").expect("workers are given --seeker");

    let service = find(&objects, "Service", "seeker");
    let grpc_port = service["spec"]["ports"]
        .as_vec()
        .and_then(|ports| ports.iter().find(|p| p["name"].as_str() == Some("grpc")))
        .and_then(|p| p["port"].as_i64())
        .expect("the Service has a grpc port");
    assert_eq!(
        url,
        format!("http://seeker:{grpc_port}"),
        "workers dial the Service"
    );

    // The Service selects the seeker's pods and not the workers'.
    let selector = &service["spec"]["selector"];
    let seeker_labels =
        &find(&objects, "Deployment", "seeker")["spec"]["template"]["metadata"]["labels"];
    let worker_labels = &workers["spec"]["template"]["metadata"]["labels"];
    let matches = |labels: &Yaml| {
        keys(selector)
            .iter()
            .all(|k| labels[k.as_str()].as_str() == selector[k.as_str()].as_str())
    };
    assert!(!keys(selector).is_empty(), "the Service has a selector");
    assert!(
        matches(seeker_labels),
        "the Service selects the seeker's pods"
    );
    assert!(
        !matches(worker_labels),
        "the Service does not select the workers"
    );
}

#[test]
fn seeker_database_url_comes_from_the_config_map() {
    let objects = default_objects();
    let seeker = find(&objects, "Deployment", "seeker");
    let c = container(seeker);
    let a = args(c);
    let db = flag_value(&a, "--db").expect("the seeker is given --db");
    let var = db
        .strip_prefix("$(")
        .and_then(|v| v.strip_suffix(')'))
        .unwrap_or_else(|| panic!("--db is an environment reference, got {db}"));
    let env = c["env"]
        .as_vec()
        .and_then(|env| env.iter().find(|e| e["name"].as_str() == Some(var)))
        .unwrap_or_else(|| panic!("the seeker defines {var}"));
    let reference = &env["valueFrom"]["configMapKeyRef"];
    let map_name = reference["name"].as_str().expect("from a ConfigMap");
    let key = reference["key"].as_str().expect("with a key");
    let map = find(&objects, "ConfigMap", map_name);
    let url = map["data"][key]
        .as_str()
        .expect("the ConfigMap holds the URL");
    assert!(
        url.starts_with("postgres://"),
        "the job table is PostgreSQL, got {url}"
    );
}

#[test]
fn manifests_pass_the_kubernetes_schema_validator() {
    let program = require_tool(
        "kubernetes-validate",
        "python3 -m pip install kubernetes-validate",
    );
    let files: Vec<_> = all_manifest_files()
        .iter()
        .map(|f| recipe_path(&format!("{K8S}/{f}")))
        .collect();
    assert!(
        files.len() >= 6,
        "all manifests are checked, found {files:?}"
    );
    let out = Command::new(program)
        .arg("--strict")
        .arg("--quiet")
        .args(&files)
        .output()
        .expect("kubernetes-validate runs");
    assert!(
        out.status.success(),
        "kubernetes-validate --strict failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
