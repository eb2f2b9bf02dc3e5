//! The sharded sweep on a real scheduler (issue 15): a one-node SLURM cluster
//! on 127.0.0.1 (munged with a generated key, slurmctld, slurmd; config,
//! state and spool in a temporary folder), a small sweep submitted through
//! `slurm/submit.sh` as an array of 4 shards plus the dependent merge job,
//! and the merged folder compared with the unsharded run, trial by trial.
//!
//! Needs the Debian packages `slurm-wlm` and `munge` and root (as CI runs;
//! `.ci/run` installs them). Without them the test prints a `skipped:` line
//! and passes, unless the environment variable `CI` is set: then it fails,
//! so CI cannot silently skip it. Everything it starts is stopped by a drop
//! guard, also when an assertion fails.

mod common;

use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

/// The daemons and clients the test needs.
const BINARIES: [&str; 7] = [
    "munged",
    "slurmctld",
    "slurmd",
    "sbatch",
    "scontrol",
    "sinfo",
    "scancel",
];

/// The sweep: 2 scenes x 2 planners x 3 trials = 12 trials, 3 per shard.
const SWEEP: [&str; 10] = [
    "--planners",
    "gpomcp_m,pomcp",
    "--scenes",
    "hidden_1,hidden_2",
    "--trials",
    "3",
    "--sims",
    "40",
    "--particles",
    "150",
];

const SHARDS: usize = 4;
const NODE: &str = "gpomcp-node";

/// Where a program is: PATH, then the sbin folders that a non-login root
/// shell may lack.
fn find(name: &str) -> Option<PathBuf> {
    which(
        name,
        &["/usr/sbin", "/sbin", "/usr/local/sbin", "/usr/local/bin"],
    )
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// Skips (prints why, returns false) or, under CI, fails when the test cannot run.
fn can_run() -> bool {
    let missing: Vec<&str> = BINARIES
        .iter()
        .copied()
        .filter(|b| find(b).is_none())
        .collect();
    let why = if !missing.is_empty() {
        format!(
            "slurm-wlm not installed (missing {}): apt-get install -y slurm-wlm munge",
            missing.join(", ")
        )
    } else if !is_root() {
        "the one-node SLURM cluster runs as root, as CI does".to_string()
    } else {
        return true;
    };
    assert!(
        !under_ci(),
        "CI is set but the SLURM test cannot run: {why}"
    );
    println!("skipped: {why}");
    false
}

/// A TCP port free right now on 127.0.0.1.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The short host name, which slurmctld insists its `SlurmctldHost` matches.
fn short_hostname() -> String {
    let h =
        std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "localhost".into());
    h.trim()
        .split('.')
        .next()
        .unwrap_or("localhost")
        .to_string()
}

/// A one-node cluster; dropping it cancels its jobs and stops its daemons.
struct Cluster {
    root: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
    jobs: Vec<String>,
}

impl Cluster {
    fn start(root: &Path) -> Cluster {
        let _ = std::fs::remove_dir_all(root);
        for d in ["munge/etc", "munge/run", "state", "spool", "log"] {
            std::fs::create_dir_all(root.join(d)).unwrap();
        }
        let mut c = Cluster {
            root: root.to_path_buf(),
            conf: root.join("slurm.conf"),
            daemons: Vec::new(),
            jobs: Vec::new(),
        };
        c.start_munge();
        std::fs::write(&c.conf, slurm_conf(root)).unwrap();
        let conf = c.conf.to_str().unwrap().to_string();
        c.spawn("slurmctld", &["-D", "-i", "-f", &conf]);
        c.spawn("slurmd", &["-D", "-N", NODE, "-f", &conf]);
        c.wait_for_idle_node();
        c
    }

    /// munged with a freshly generated key, on its own socket.
    fn start_munge(&mut self) {
        let m = self.root.join("munge");
        std::fs::set_permissions(m.join("etc"), std::fs::Permissions::from_mode(0o700)).unwrap();
        std::fs::set_permissions(m.join("run"), std::fs::Permissions::from_mode(0o755)).unwrap();
        let key = m.join("etc/munge.key");
        let mut bytes = vec![0u8; 1024];
        std::io::Read::read_exact(
            &mut std::fs::File::open("/dev/urandom").unwrap(),
            &mut bytes,
        )
        .unwrap();
        std::fs::write(&key, bytes).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        let s = |p: &str| m.join(p).to_str().unwrap().to_string();
        self.spawn(
            "munged",
            &[
                "-F",
                "-f",
                &format!("--socket={}", s("run/munge.socket")),
                &format!("--key-file={}", key.display()),
                &format!("--log-file={}", s("munged.log")),
                &format!("--pid-file={}", s("run/munged.pid")),
                &format!("--seed-file={}", s("munged.seed")),
            ],
        );
        self.wait_until(Duration::from_secs(20), "munged's socket", |c| {
            c.root.join("munge/run/munge.socket").exists()
        });
    }

    /// Starts a daemon in the foreground, its output in `log/NAME.out`.
    fn spawn(&mut self, name: &'static str, args: &[&str]) {
        let log = std::fs::File::create(self.root.join(format!("log/{name}.out"))).unwrap();
        let child = Command::new(find(name).unwrap())
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.daemons.push((name, child));
    }

    /// A SLURM client command against this cluster.
    fn client(&self, name: &str) -> Command {
        let mut c = Command::new(find(name).unwrap());
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn output(&self, name: &str, args: &[&str]) -> String {
        self.client(name)
            .args(args)
            .output()
            .map(|o| text(&o.stdout) + &text(&o.stderr))
            .unwrap_or_else(|e| format!("{name} failed: {e}"))
    }

    fn wait_until(&self, limit: Duration, what: &str, ready: impl Fn(&Self) -> bool) {
        let start = Instant::now();
        while !ready(self) {
            assert!(
                start.elapsed() < limit,
                "{what} not ready within {limit:?}\n{}",
                self.diagnostics()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn wait_for_idle_node(&self) {
        self.wait_until(Duration::from_secs(60), "the node", |c| {
            c.output("sinfo", &["-h", "-n", NODE, "-o", "%t"]).trim() == "idle"
        });
    }

    /// The states of a job's tasks (one per array task).
    fn job_states(&self, id: &str) -> Vec<String> {
        self.output("scontrol", &["show", "job", "-o", id])
            .split_whitespace()
            .filter_map(|w| w.strip_prefix("JobState="))
            .map(String::from)
            .collect()
    }

    /// Waits until every task of job `id` has ended; returns their states.
    fn wait_for_job(&self, id: &str, limit: Duration) -> Vec<String> {
        const RUNNING: [&str; 6] = [
            "PENDING",
            "CONFIGURING",
            "RUNNING",
            "COMPLETING",
            "SUSPENDED",
            "REQUEUED",
        ];
        let start = Instant::now();
        loop {
            let states = self.job_states(id);
            if !states.is_empty() && states.iter().all(|s| !RUNNING.contains(&s.as_str())) {
                return states;
            }
            assert!(
                start.elapsed() < limit,
                "job {id} still {states:?} after {limit:?}\n{}",
                self.diagnostics()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// The daemons' logs and the queue, for a failure message.
    fn diagnostics(&self) -> String {
        let mut d = format!("squeue:\n{}", self.output("squeue", &["-t", "all"]));
        for log in [
            "log/slurmctld.log",
            "log/slurmd.log",
            "log/munged.out",
            "munge/munged.log",
        ] {
            let t = std::fs::read_to_string(self.root.join(log)).unwrap_or_default();
            let tail: Vec<&str> = t.lines().rev().take(25).collect();
            d += &format!("\n--- {log} (last lines)\n");
            d += &tail.into_iter().rev().collect::<Vec<_>>().join("\n");
        }
        d
    }

    /// Cancels the jobs, stops the daemons (TERM, then KILL after 10 s) and
    /// returns those that had to be killed. Safe to call twice.
    fn stop(&mut self) -> Vec<&'static str> {
        if !self.jobs.is_empty() {
            let _ = self.client("scancel").args(&self.jobs).output();
            self.jobs.clear();
        }
        let mut killed = Vec::new();
        while let Some((name, mut child)) = self.daemons.pop() {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
            let start = Instant::now();
            while matches!(child.try_wait(), Ok(None)) && start.elapsed() < Duration::from_secs(10)
            {
                std::thread::sleep(Duration::from_millis(100));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
                killed.push(name);
            }
            let _ = child.wait();
        }
        killed
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.stop();
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.root);
        }
    }
}

/// `slurm.conf` for one node on 127.0.0.1 with free ports, munge on our
/// socket, no cgroups or accounting (a container has neither), root as the
/// SLURM user, and jobs whose dependency can no longer be met cancelled.
fn slurm_conf(root: &Path) -> String {
    let cpus = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(4);
    let r = root.display();
    format!(
        "ClusterName=gpomcptest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={d_port}
AuthType=auth/munge
AuthInfo=socket={r}/munge/run/munge.socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation={r}/state
SlurmdSpoolDir={r}/spool
SlurmctldPidFile={r}/slurmctld.pid
SlurmdPidFile={r}/slurmd.pid
SlurmctldLogFile={r}/log/slurmctld.log
SlurmdLogFile={r}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/builtin
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
DependencyParameters=kill_invalid_depend
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=600
KillWait=5
NodeName={NODE} NodeAddr=127.0.0.1 NodeHostname={NODE} CPUs={cpus} RealMemory=500 State=UNKNOWN
PartitionName=debug Nodes={NODE} Default=YES MaxTime=INFINITE State=UP
",
        host = short_hostname(),
        ctld_port = free_port(),
        d_port = free_port(),
    )
}

/// One end-to-end scenario, so one function: the sharded sweep runs on the test
/// cluster, and its merge is compared with the unsharded run of the same sweep.
#[test]
fn a_sweep_sharded_on_slurm_merges_into_the_unsharded_run() {
    if !can_run() {
        return;
    }
    let dir = tmp("slurm");
    let full = dir.join("full");
    let mut args = vec!["experiment", "--jobs=2", "--out", full.to_str().unwrap()];
    args.extend(SWEEP);
    ok(&args);

    let root = std::env::temp_dir().join(format!("gpomcp-slurm-{}", std::process::id()));
    let mut cluster = Cluster::start(&root);
    let out = dir.join("sharded");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../slurm/submit.sh");
    let submitted = cluster
        .client("bash")
        .arg(script)
        .args(["-n", &SHARDS.to_string(), out.to_str().unwrap()])
        .args(SWEEP)
        .env("GPOMCP", env!("CARGO_BIN_EXE_gpomcp"))
        .output()
        .expect("bash runs");
    let so = text(&submitted.stdout);
    assert!(
        submitted.status.success(),
        "submit.sh failed:\n{so}\n{}",
        text(&submitted.stderr)
    );
    let ids: Vec<String> = so.split_whitespace().map(String::from).collect();
    assert_eq!(
        ids.len(),
        2,
        "submit.sh prints the array and merge job ids: {so}"
    );
    cluster.jobs = ids.clone();

    let merge = cluster.wait_for_job(&ids[1], Duration::from_secs(300));
    let shards = cluster.wait_for_job(&ids[0], Duration::from_secs(30));
    let job_log = |name: &str| std::fs::read_to_string(out.join(name)).unwrap_or_default();
    let merge_log = job_log(&format!("slurm-merge-{}.out", ids[1]));
    assert_eq!(
        merge,
        ["COMPLETED"],
        "merge job\n{merge_log}\n{}",
        cluster.diagnostics()
    );
    assert_eq!(shards, vec!["COMPLETED"; SHARDS], "shard tasks");

    for i in 0..SHARDS {
        let rows = json_lines(&out.join(format!("shard-{i}-of-{SHARDS}/trials.jsonl")));
        assert_eq!(
            rows.len(),
            12 / SHARDS,
            "shard {i} ran its third of the trials"
        );
        let log = job_log(&format!("slurm-{}_{i}.out", ids[0]));
        assert!(
            log.contains(&format!("[1/{}, ", 12 / SHARDS)),
            "shard {i} log:\n{log}"
        );
        assert!(
            !log.contains('\r') && !log.contains('\u{1b}'),
            "no progress bar in a log: {log:?}"
        );
    }
    let merged = json_lines(&out.join("trials.jsonl"));
    let unsharded = json_lines(&full.join("trials.jsonl"));
    assert_eq!(merged.len(), 12);
    assert_eq!(outcomes(&merged), outcomes(&unsharded), "trial by trial");
    let md = |d: &Path| outcome_table(&std::fs::read_to_string(d.join("table.md")).unwrap());
    assert_eq!(md(&out), md(&full));
    assert!(
        merge_log.contains("merged 4 shard folders: 12 trials"),
        "{merge_log}"
    );

    let killed = cluster.stop();
    assert!(
        killed.is_empty(),
        "daemons that ignored SIGTERM: {killed:?}"
    );
}
