//! The atlas on a real single-node Slurm: munged, slurmctld and slurmd
//! started as root with a generated slurm.conf and every file in a temporary
//! folder (own munge socket and ports, so nothing of the machine's is used),
//! `scripts/slurm/atlas.sbatch` submits a 4-task array of a small atlas and
//! the dependent merge job, and the merged atlas.csv must equal the
//! one-machine run bit for bit (timing columns excluded). The daemons are
//! stopped by the pids in their pid files.
//!
//! Skipped with a printed reason when the Slurm and MUNGE programs are
//! missing or cannot start, except under CI (`CI=true`), where `.ci/run`
//! installs them (`apt-get install -y slurm-wlm munge`) and a skip is a
//! failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod atlas_util;
use atlas_util::*;

const PROGRAMS: [&str; 6] = [
    "munged",
    "mungekey",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
];

fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// Skip (print why) or, under CI, fail.
fn skip(why: &str) {
    if ci() {
        panic!("CI=true but the Slurm test cannot run: {why}");
    }
    eprintln!("atlas_slurm: SKIPPED: {why}");
}

fn found(p: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {p}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// The daemons this test started: stopped on drop, by their pid files.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for name in ["slurmd", "slurmctld", "munged"] {
            let pid = std::fs::read_to_string(self.dir.join(format!("{name}.pid")))
                .ok()
                .and_then(|p| p.trim().parse::<u32>().ok());
            if let Some(pid) = pid {
                let _ = Command::new("kill").arg(pid.to_string()).status();
                // wait for it to end (bounded), so the next start finds the ports free
                let t0 = Instant::now();
                while Path::new(&format!("/proc/{pid}")).exists()
                    && t0.elapsed() < Duration::from_secs(10)
                {
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        }
    }
}

fn run(cmd: &mut Command) -> Result<String, String> {
    let o = cmd.output().map_err(|e| format!("{cmd:?}: {e}"))?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    } else {
        Err(format!(
            "{cmd:?}: {}\n{}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ))
    }
}

fn slurm_conf(d: &Path, host: &str) -> String {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    // ports of their own, from this process id
    let port = 17000 + (std::process::id() % 900) * 2;
    let p = |f: &str| d.join(f).display().to_string();
    format!(
        "ClusterName=atlastest\nSlurmctldHost={host}\nSlurmctldPort={port}\nSlurmdPort={}\n\
         SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nCredType=cred/munge\n\
         AuthInfo=socket={}\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
         SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
         ReturnToService=2\nStateSaveLocation={}\nSlurmdSpoolDir={}\nSlurmctldPidFile={}\n\
         SlurmdPidFile={}\nSlurmctldLogFile={}\nSlurmdLogFile={}\nMpiDefault=none\n\
         NodeName={host} CPUs={cpus} State=UNKNOWN\n\
         PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
        port + 1,
        p("munge.sock"),
        p("state"),
        p("spool"),
        p("slurmctld.pid"),
        p("slurmd.pid"),
        p("slurmctld.log"),
        p("slurmd.log"),
    )
}

/// Start munged, slurmctld and slurmd; wait until the node is idle.
fn start(d: &Path) -> Result<Cluster, String> {
    let host = run(Command::new("hostname").arg("-s"))?.trim().to_string();
    for sub in ["state", "spool"] {
        std::fs::create_dir_all(d.join(sub)).map_err(|e| e.to_string())?;
    }
    let conf = d.join("slurm.conf");
    std::fs::write(&conf, slurm_conf(d, &host)).map_err(|e| e.to_string())?;
    let key = d.join("munge.key");
    run(Command::new("mungekey").arg("-c").arg("-k").arg(&key))?;
    let cluster = Cluster {
        dir: d.to_path_buf(),
        conf: conf.clone(),
    };
    let p = |f: &str| d.join(f).display().to_string();
    run(Command::new("munged").args([
        "--force".to_string(),
        format!("--socket={}", p("munge.sock")),
        format!("--key-file={}", key.display()),
        format!("--pid-file={}", p("munged.pid")),
        format!("--log-file={}", p("munged.log")),
        format!("--seed-file={}", p("munged.seed")),
    ]))?;
    run(Command::new("slurmctld")
        .arg("-f")
        .arg(&conf)
        .env("SLURM_CONF", &conf))?;
    std::thread::sleep(Duration::from_secs(1));
    run(Command::new("slurmd")
        .arg("-f")
        .arg(&conf)
        .env("SLURM_CONF", &conf))?;
    let t0 = Instant::now();
    loop {
        let state = run(Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .env("SLURM_CONF", &conf));
        if state.as_deref().is_ok_and(|s| s.trim() == "idle") {
            return Ok(cluster);
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let log = std::fs::read_to_string(d.join("slurmctld.log")).unwrap_or_default();
            return Err(format!(
                "the node did not become idle in 60 s ({state:?}); slurmctld.log:\n{log}"
            ));
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
fn slurm_array_of_an_atlas_merges_into_the_one_machine_atlas() {
    if let Some(p) = PROGRAMS.iter().find(|p| !found(p)) {
        return skip(&format!(
            "`{p}` not found (apt-get install -y slurm-wlm munge)"
        ));
    }
    if !is_root() {
        return skip("the daemons are started as root here, and this is not root");
    }
    let d = tmp("slurm");
    let cluster = match start(&d) {
        Ok(c) => c,
        Err(e) => return skip(&format!("Slurm did not start: {e}")),
    };
    let spec = write(&d, "tiny.ron", &tiny_spec(""));
    let xtask = env!("CARGO_BIN_EXE_xtask");
    let local = d.join("local");
    let o = Command::new(xtask)
        .args(["atlas", "--quiet", "--spec"])
        .arg(&spec)
        .arg("--out")
        .arg(&local)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let out = d.join("slurm");
    let ids = run(Command::new("bash")
        .arg(root().join("scripts/slurm/atlas.sbatch"))
        .arg(&spec)
        .arg(&out)
        .arg("4")
        .current_dir(root())
        .env("XTASK", xtask)
        .env("SLURM_CONF", &cluster.conf))
    .unwrap();
    let ids: Vec<String> = ids
        .lines()
        .last()
        .unwrap_or("")
        .split_whitespace()
        .map(String::from)
        .collect();
    assert_eq!(ids.len(), 2, "array and merge job ids: {ids:?}");
    let t0 = Instant::now();
    loop {
        let q = run(Command::new("squeue")
            .args(["-h", "-j", &ids.join(",")])
            .env("SLURM_CONF", &cluster.conf))
        .unwrap_or_default();
        if q.trim().is_empty() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "jobs still queued after 300 s:\n{q}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let logs = || {
        std::fs::read_dir(&out)
            .map(|r| {
                r.filter_map(Result::ok)
                    .filter(|e| e.file_name().to_string_lossy().starts_with("slurm-"))
                    .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                    .collect::<Vec<_>>()
                    .join("\n")
            })
            .unwrap_or_default()
    };
    for k in 0..4 {
        let rows = csv_without_timing(&out.join(format!("shard-{k}")));
        assert_eq!(
            rows.len(),
            1 + 2,
            "shard {k} has 2 of the 8 runs\n{}",
            logs()
        );
    }
    assert!(
        out.join("atlas.csv").exists(),
        "no merged atlas\n{}",
        logs()
    );
    assert_eq!(
        csv_without_timing(&out),
        csv_without_timing(&local),
        "{}",
        logs()
    );
    drop(cluster);
    let _ = std::fs::remove_dir_all(&d);
}
