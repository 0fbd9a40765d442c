//! The Kubernetes manifests in `deploy/k8s/`, checked offline: every document parses, the
//! kinds the deployment needs are there, names and ports agree across them (probes, Service,
//! Ingress, HPA and PDB all reach the Deployment), secrets are mounted read-only, and the
//! container's arguments are flags `cas-server serve` accepts.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::Path;

use clap::Parser;
use yaml_rust2::{Yaml as Value, YamlLoader};

/// The documents of the `*.yaml` files directly in `deploy/<folder>` (what `kubectl apply -f
/// deploy/<folder>` applies).
fn documents_in(folder: &str) -> Vec<(String, Value)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .join(folder);
    let mut docs = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap();
        let parsed =
            YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        for value in parsed {
            let kind = value["kind"]
                .as_str()
                .unwrap_or_else(|| panic!("{}: no kind", file.display()));
            docs.push((kind.to_owned(), value));
        }
    }
    docs
}

fn one<'a>(docs: &'a [(String, Value)], kind: &str) -> &'a Value {
    let found: Vec<&Value> = docs
        .iter()
        .filter(|(k, _)| k == kind)
        .map(|(_, v)| v)
        .collect();
    assert_eq!(found.len(), 1, "one {kind}");
    found[0]
}

fn str_of(v: &Value) -> &str {
    v.as_str().unwrap_or_else(|| panic!("not a string: {v:?}"))
}

/// `cas-server serve`'s arguments, as clap sees them.
#[derive(Parser, Debug)]
struct Serve {
    #[command(flatten)]
    args: cas_server::serve::ServeArgs,
}

fn documents() -> Vec<(String, Value)> {
    documents_in("k8s")
}

#[test]
fn the_manifests_fit_together() {
    let docs = documents();
    // Applying the serving folder starts no build.
    assert!(docs.iter().all(|(kind, _)| kind != "Job"));
    let deployment = one(&docs, "Deployment");
    let name = str_of(&deployment["metadata"]["name"]);
    let labels = &deployment["spec"]["template"]["metadata"]["labels"];
    assert!(!labels.is_badvalue());
    assert_eq!(&deployment["spec"]["selector"]["matchLabels"], labels);
    let replicas = deployment["spec"]["replicas"].as_i64().unwrap();
    assert!(replicas >= 2, "replicas that can take each other's clients");

    let container = &deployment["spec"]["template"]["spec"]["containers"][0];
    let ports: BTreeMap<&str, i64> = container["ports"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|p| (str_of(&p["name"]), p["containerPort"].as_i64().unwrap()))
        .collect();
    for probe in ["readinessProbe", "livenessProbe"] {
        let port = str_of(&container[probe]["httpGet"]["port"]);
        assert!(ports.contains_key(port), "{probe} on {port}");
        assert_eq!(str_of(&container[probe]["httpGet"]["path"]), "/healthz");
    }
    assert!(
        container["lifecycle"]["preStop"].is_hash(),
        "a preStop drain"
    );

    // Arguments: real flags; the mounted files are where the arguments say.
    let args: Vec<&str> = container["args"]
        .as_vec()
        .unwrap()
        .iter()
        .map(str_of)
        .collect();
    let parsed = Serve::try_parse_from(
        ["serve", "/models/m.cas"]
            .into_iter()
            .chain(args.iter().copied()),
    )
    .unwrap_or_else(|e| panic!("{args:?}: {e}"));
    let mounts: BTreeMap<&str, &Value> = container["volumeMounts"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|m| (str_of(&m["mountPath"]), m))
        .collect();
    let files = [
        parsed.args.tls_cert.clone(),
        parsed.args.tls_key.clone(),
        parsed.args.token_key.clone(),
    ];
    for file in files {
        let file = file.expect("TLS and tokens are on in the cluster");
        let dir = file.parent().unwrap().to_str().unwrap();
        let mount = mounts
            .get(dir)
            .unwrap_or_else(|| panic!("{} not mounted", file.display()));
        assert_eq!(mount["readOnly"].as_bool(), Some(true), "{dir}");
    }
    let metrics = parsed
        .args
        .metrics_http
        .expect("metrics on a port of their own");
    assert_eq!(ports.get("metrics"), Some(&i64::from(metrics.port())));
    let volumes: Vec<&str> = deployment["spec"]["template"]["spec"]["volumes"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|v| str_of(&v["name"]))
        .collect();
    for m in mounts.values() {
        assert!(volumes.contains(&str_of(&m["name"])), "{m:?}");
    }
    let annotations = &deployment["spec"]["template"]["metadata"]["annotations"];
    assert_eq!(
        str_of(&annotations["prometheus.io/port"])
            .parse::<u16>()
            .ok(),
        Some(metrics.port())
    );

    let service = one(&docs, "Service");
    let service_name = str_of(&service["metadata"]["name"]);
    assert_eq!(&service["spec"]["selector"], labels);
    let service_ports: Vec<&str> = service["spec"]["ports"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|p| {
            let target = str_of(&p["targetPort"]);
            assert!(ports.contains_key(target), "Service targets {target}");
            str_of(&p["name"])
        })
        .collect();

    let ingress = one(&docs, "Ingress");
    for rule in ingress["spec"]["rules"].as_vec().unwrap() {
        for path in rule["http"]["paths"].as_vec().unwrap() {
            let backend = &path["backend"]["service"];
            assert_eq!(str_of(&backend["name"]), service_name);
            assert!(service_ports.contains(&str_of(&backend["port"]["name"])));
        }
    }
    let timeout =
        &ingress["metadata"]["annotations"]["nginx.ingress.kubernetes.io/proxy-read-timeout"];
    assert!(
        str_of(timeout).parse::<u32>().unwrap() >= 600,
        "streams outlive a minute"
    );

    let hpa = one(&docs, "HorizontalPodAutoscaler");
    assert_eq!(str_of(&hpa["spec"]["scaleTargetRef"]["name"]), name);
    assert!(hpa["spec"]["minReplicas"].as_i64().unwrap() >= 2);
    let pdb = one(&docs, "PodDisruptionBudget");
    assert_eq!(&pdb["spec"]["selector"]["matchLabels"], labels);
}

/// `cas-server build`'s arguments, as clap sees them.
#[derive(Parser, Debug)]
struct Build {
    #[command(flatten)]
    args: cas_server::cli::build::BuildArgs,
}

#[test]
fn the_build_jobs_run_the_three_steps_on_one_work_volume() {
    let docs = documents_in("k8s/build");
    let jobs: BTreeMap<&str, &Value> = docs
        .iter()
        .filter(|(k, _)| k == "Job")
        .map(|(_, v)| (str_of(&v["metadata"]["name"]), v))
        .collect();
    let mut work_claims = Vec::new();
    let mut steps = Vec::new();
    for (name, job) in &jobs {
        let pod = &job["spec"]["template"]["spec"];
        assert_eq!(str_of(&pod["restartPolicy"]), "Never", "{name}");
        let container = &pod["containers"][0];
        let command: Vec<&str> = container["command"]
            .as_vec()
            .unwrap()
            .iter()
            .map(str_of)
            .collect();
        assert_eq!(command, ["cas-server"], "{name}");
        let args: Vec<String> = container["args"]
            .as_vec()
            .unwrap()
            .iter()
            // Kubernetes puts the pod's index there; any index parses the same.
            .map(|a| str_of(a).replace("$(JOB_COMPLETION_INDEX)", "3"))
            .collect();
        assert_eq!(args.first().map(String::as_str), Some("build"), "{name}");
        let parsed = Build::try_parse_from(args.iter().map(String::as_str))
            .unwrap_or_else(|e| panic!("{name}: {args:?}: {e}"));
        let work = parsed.args.work_dir.clone().expect("a work folder");
        let mounts: BTreeMap<&str, &Value> = container["volumeMounts"]
            .as_vec()
            .unwrap()
            .iter()
            .map(|m| (str_of(&m["mountPath"]), m))
            .collect();
        let work_mount = mounts
            .get(work.to_str().unwrap())
            .unwrap_or_else(|| panic!("{name}: {} not mounted", work.display()));
        assert_ne!(work_mount["readOnly"].as_bool(), Some(true), "{name}");
        let volumes = pod["volumes"].as_vec().unwrap();
        let claim_of = |volume: &str| {
            volumes
                .iter()
                .find(|v| str_of(&v["name"]) == volume)
                .map(|v| str_of(&v["persistentVolumeClaim"]["claimName"]).to_owned())
                .unwrap_or_else(|| panic!("{name}: no volume {volume}"))
        };
        work_claims.push(claim_of(str_of(&work_mount["name"])));
        if parsed.args.plan {
            steps.push("plan");
            for input in &parsed.args.inputs {
                let dir = input.parent().unwrap().to_str().unwrap();
                assert!(
                    mounts.contains_key(dir),
                    "{name}: {} not mounted",
                    input.display()
                );
            }
        } else if parsed.args.subtree.is_some() {
            steps.push("subtree");
            assert_eq!(str_of(&job["spec"]["completionMode"]), "Indexed", "{name}");
            assert!(job["spec"]["completions"].as_i64().unwrap() >= 1);
        } else if parsed.args.assemble {
            steps.push("assemble");
            // The archive lands where the Deployment serves models from.
            let output = parsed.args.output.clone().expect("an output");
            let dir = output.parent().unwrap().to_str().unwrap();
            let mount = mounts
                .get(dir)
                .unwrap_or_else(|| panic!("{name}: {dir} not mounted"));
            assert_ne!(mount["readOnly"].as_bool(), Some(true));
            assert_eq!(claim_of(str_of(&mount["name"])), "cas-models");
        }
    }
    steps.sort_unstable();
    assert_eq!(steps, ["assemble", "plan", "subtree"]);
    work_claims.dedup();
    assert_eq!(
        work_claims.len(),
        1,
        "one shared work volume: {work_claims:?}"
    );
}

/// `docker compose --profile replicas`: two replicas of the same image and models behind the
/// balancer, which mounts `deploy/haproxy.cfg`; the configuration names both replicas in each
/// backend and is valid to HAProxy itself when it is installed (CI installs it). The failover
/// test runs the same file with real replicas.
#[test]
fn the_compose_replicas_sit_behind_the_shipped_balancer() {
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    let compose = std::fs::read_to_string(deploy.join("compose.yaml")).unwrap();
    let doc = &YamlLoader::load_from_str(&compose).unwrap()[0];
    let services = &doc["services"];
    let single = &services["cas-server"];
    for name in ["cas-a", "cas-b"] {
        let replica = &services[name];
        assert_eq!(
            replica["build"], single["build"],
            "{name} builds another image"
        );
        assert_eq!(
            replica["volumes"], single["volumes"],
            "{name} serves other models"
        );
        assert_eq!(str_of(&replica["profiles"][0]), "replicas");
    }
    let balancer = &services["balancer"];
    assert_eq!(str_of(&balancer["profiles"][0]), "replicas");
    let mounts: Vec<&str> = balancer["volumes"]
        .as_vec()
        .unwrap()
        .iter()
        .map(str_of)
        .collect();
    assert!(
        mounts.iter().any(|m| m.starts_with("./haproxy.cfg:")),
        "{mounts:?}"
    );
    let cfg = std::fs::read_to_string(deploy.join("haproxy.cfg")).unwrap();
    for backend in ["\nbackend replicas_tcp", "\nbackend replicas_http"] {
        let body = cfg.split(backend).nth(1).unwrap();
        let body = body.split("\nfrontend").next().unwrap();
        for name in ["cas-a", "cas-b"] {
            assert!(
                body.contains(&format!("server {name} {name}:")),
                "{} lacks {name}",
                backend.trim()
            );
        }
        assert!(body.contains("option httpchk GET /healthz"), "{backend}");
    }
    match std::process::Command::new("haproxy")
        .args(["-c", "-f"])
        .arg(deploy.join("haproxy.cfg"))
        .output()
    {
        Ok(out) => assert!(
            out.status.success(),
            "haproxy -c: {}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(_) => assert!(
            !std::env::var("CAS_WINDOW_REQUIRED").is_ok_and(|v| v == "1"),
            "haproxy is not installed (CAS_WINDOW_REQUIRED=1)"
        ),
    }
}
