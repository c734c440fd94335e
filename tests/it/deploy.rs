//! The shipped cluster deployment files: shapes that a cluster would reject
//! or that would silently run the wrong shards. (The Slurm scripts run for
//! real in `tests/slurm/e2e.sh`, which `.ci/run` calls.)

use yaml_rust2::{Yaml, YamlLoader};

fn load(path: &str) -> Yaml {
    let text = std::fs::read_to_string(path).unwrap();
    let mut docs = YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(docs.len(), 1, "{path}: one document");
    docs.remove(0)
}

fn container_script(job: &Yaml) -> String {
    let c = &job["spec"]["template"]["spec"]["containers"][0];
    let mut parts: Vec<String> = Vec::new();
    for key in ["command", "args"] {
        if let Some(v) = c[key].as_vec() {
            parts.extend(v.iter().filter_map(|x| x.as_str().map(String::from)));
        }
    }
    parts.join(" ")
}

#[test]
fn the_indexed_job_wires_its_index_to_shard_from_env() {
    let job = load("deploy/k8s/campaign-indexed-job.yaml");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    assert_eq!(job["kind"].as_str(), Some("Job"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let n = spec["completions"].as_i64().expect("completions");
    assert!(n > 1);
    assert_eq!(
        spec["template"]["spec"]["restartPolicy"].as_str(),
        Some("Never")
    );
    let script = container_script(&job);
    assert!(script.contains("platoon campaign run"), "{script}");
    assert!(script.contains("--shard-from-env"), "{script}");
    assert!(
        script.contains(&format!("--shard-count {n}")),
        "--shard-count must equal completions ({n}): {script}"
    );
    assert!(
        script.contains("JOB_COMPLETION_INDEX"),
        "each index needs its own --out: {script}"
    );
    // the command runs through a shell, so $((...)) is expanded
    assert_eq!(
        job["spec"]["template"]["spec"]["containers"][0]["command"][0].as_str(),
        Some("sh")
    );
}

#[test]
fn the_merge_job_merges_every_shard() {
    let job = load("deploy/k8s/merge-job.yaml");
    assert_eq!(job["kind"].as_str(), Some("Job"));
    let script = container_script(&job);
    assert!(
        script.contains("platoon campaign merge /results/shard-*"),
        "{script}"
    );
    let shards = load("deploy/k8s/campaign-indexed-job.yaml");
    let claim = |j: &Yaml| {
        j["spec"]["template"]["spec"]["volumes"]
            .as_vec()
            .unwrap()
            .iter()
            .find_map(|v| {
                v["persistentVolumeClaim"]["claimName"]
                    .as_str()
                    .map(String::from)
            })
    };
    assert_eq!(
        claim(&job),
        claim(&shards),
        "both Jobs share the results volume"
    );
}

#[test]
fn the_slurm_scripts_are_valid_bash_and_chain_the_merge_after_the_array() {
    for f in [
        "deploy/slurm/shard.sbatch",
        "deploy/slurm/merge.sbatch",
        "deploy/slurm/submit.sh",
        "tests/slurm/e2e.sh",
    ] {
        let o = std::process::Command::new("bash")
            .args(["-n", f])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let submit = std::fs::read_to_string("deploy/slurm/submit.sh").unwrap();
    assert!(
        submit.contains("--dependency=\"afterok:$array\"")
            && submit.contains("--kill-on-invalid-dep=yes")
    );
    let shard = std::fs::read_to_string("deploy/slurm/shard.sbatch").unwrap();
    assert!(shard.contains("--shard-from-env"));
}
