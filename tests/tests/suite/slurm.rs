//! The sweep's job files on a real Slurm and a Kubernetes schema (docs/sweep.md, "On a
//! cluster"): `deploy/slurm/*.sbatch` run on a one-node cluster this test starts on
//! localhost, `deploy/k8s/sweep-job.yaml` checked against the Job schema. Both need what
//! `.ci/run` installs (Debian's slurm-wlm and munge, root; PyPI's kubernetes-validate) and
//! say on a `skipped:` line what is missing elsewhere.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::hil::text;
use tests::{can_run, plant_bin, program_missing, scratch};

const INSTALL: &str = "apt-get install slurm-wlm munge";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Why a one-node cluster cannot start here, if it cannot.
fn slurm_missing() -> Option<String> {
    let tools = [
        "sbatch",
        "scancel",
        "scontrol",
        "sinfo",
        "squeue",
        "slurmctld",
        "slurmd",
        "munged",
        "mungekey",
    ];
    if let Some(why) = tools.iter().find_map(|t| program_missing(t, INSTALL)) {
        return Some(why);
    }
    let uid = Command::new("id").arg("-u").output().ok();
    let root = uid.is_some_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    (!root).then(|| "slurmd runs jobs as their user and must be root: run the tests as root".into())
}

/// A port nobody listens on now (the kernel's pick).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// munged, slurmctld and slurmd of this test's own: their files in a temporary directory,
/// their ports picked free, so two runs at once never meet. Stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    node: String,
    munged: Option<Child>,
    daemons: Vec<Child>,
}

impl Cluster {
    fn start() -> Cluster {
        // Short and world-traversable: munged's socket path must be (108 bytes at most, and
        // every directory on it o+x).
        let dir = std::env::temp_dir().join(format!("slurm-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for d in ["state", "spool", "log", "munge"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let host = Command::new("hostname").arg("-s").output().unwrap();
        let node = String::from_utf8_lossy(&host.stdout).trim().to_string();
        let mut c = Cluster {
            conf: dir.join("slurm.conf"),
            dir,
            node,
            munged: None,
            daemons: Vec::new(),
        };
        let m = c.dir.join("munge");
        let key = m.join("munge.key");
        let o = Command::new("mungekey")
            .arg("-c")
            .arg("-k")
            .arg(&key)
            .output()
            .unwrap();
        assert!(o.status.success(), "mungekey: {}", text(&o));
        let socket = m.join("munge.socket");
        c.munged = Some(
            Command::new("munged")
                .arg("-F")
                .arg("-S")
                .arg(&socket)
                .arg(format!("--key-file={}", key.display()))
                .arg(format!("--pid-file={}", m.join("munged.pid").display()))
                .arg(format!("--seed-file={}", m.join("munged.seed").display()))
                .arg(format!("--log-file={}", m.join("munged.log").display()))
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        wait_for("munged's socket", Duration::from_secs(10), || socket.exists());
        let (ctld_port, slurmd_port) = loop {
            let (a, b) = (free_port(), free_port());
            if a != b {
                break (a, b);
            }
        };
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let d = c.dir.display();
        let conf = format!(
            "ClusterName=t{pid}\n\
             SlurmctldHost={node}(127.0.0.1)\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={slurmd_port}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             MpiDefault=none\n\
             MailProg=/bin/true\n\
             ReturnToService=2\n\
             SchedulerType=sched/backfill\n\
             SchedulerParameters=batch_sched_delay=0,sched_min_interval=0\n\
             MinJobAge=4\n\
             NodeName={node} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=debug Nodes={node} Default=YES MaxTime=INFINITE State=UP\n",
            pid = std::process::id(),
            node = c.node,
            socket = socket.display(),
        );
        std::fs::write(&c.conf, conf).unwrap();
        for (daemon, extra) in [("slurmctld", vec![]), ("slurmd", vec!["-N", c.node.as_str()])] {
            let log = std::fs::File::create(c.dir.join("log").join(format!("{daemon}.out"))).unwrap();
            let child = Command::new(daemon)
                .arg("-D")
                .args(&extra)
                .arg("-f")
                .arg(&c.conf)
                .stdout(log.try_clone().unwrap())
                .stderr(log)
                .spawn()
                .unwrap();
            c.daemons.push(child);
        }
        let node = c.node.clone();
        wait_for("the node idle in sinfo", Duration::from_secs(60), || {
            let o = c.client("sinfo").args(["-h", "-n", &node, "-o", "%T"]).output();
            o.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        c
    }

    /// A client command of this cluster.
    fn client(&self, program: &str) -> Command {
        let mut cmd = Command::new(program);
        cmd.env("SLURM_CONF", &self.conf);
        cmd
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for f in ["slurmctld.log", "slurmd.log", "slurmctld.out", "slurmd.out"] {
            let t = std::fs::read_to_string(self.dir.join("log").join(f)).unwrap_or_default();
            let tail: Vec<&str> = t.lines().rev().take(15).collect();
            s += &format!(
                "--- {f}\n{}\n",
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
        s
    }

    /// A field of `scontrol show job ID` (the first record's), or None once Slurm has
    /// forgotten the job.
    fn field(&self, id: &str, name: &str) -> Option<String> {
        let o = self.client("scontrol").args(["show", "job", id]).output().ok()?;
        let t = String::from_utf8_lossy(&o.stdout).to_string();
        let key = format!("{name}=");
        t.split_whitespace()
            .find_map(|w| w.strip_prefix(key.as_str()))
            .map(str::to_string)
    }

    fn state(&self, id: &str) -> Option<String> {
        self.field(id, "JobState")
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // scontrol shutdown leaves a running job's slurmstepd and script alive: the jobs go
        // first (a test that failed midway may leave some).
        let _ = self.client("scancel").args(["--user", "root"]).output();
        let until = Instant::now() + Duration::from_secs(15);
        while Instant::now() < until {
            let q = self.client("squeue").args(["-h", "-o", "%i"]).output();
            if q.map_or(true, |q| {
                !q.status.success() || q.stdout.iter().all(u8::is_ascii_whitespace)
            }) {
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        let _ = self.client("scontrol").arg("shutdown").output();
        for mut d in self.daemons.drain(..) {
            let until = Instant::now() + Duration::from_secs(10);
            while Instant::now() < until && matches!(d.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(100));
            }
            let _ = d.kill();
            let _ = d.wait();
        }
        if let Some(mut m) = self.munged.take() {
            let _ = m.kill();
            let _ = m.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A child killed and reaped if the test ends first (an `sbatch --wait` of a failed test).
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for(what: &str, timeout: Duration, mut ready: impl FnMut() -> bool) {
    let until = Instant::now() + timeout;
    while !ready() {
        assert!(Instant::now() < until, "{what}: not within {timeout:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `plant sweep-merge --out OUT SHARD_DIR...` over the shard directories of `dir`.
fn merge(dir: &Path, out: &Path) -> Output {
    let mut shards: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("shard-"))
        .collect();
    shards.sort();
    Command::new(plant_bin())
        .args(["sweep-merge", "--out"])
        .arg(out)
        .args(&shards)
        .output()
        .unwrap()
}

/// The `quick` sweep as a 3-task job array of `deploy/slurm/sweep-array.sbatch`, through
/// `sbatch --wait`: one task cancelled with `scancel` before it ran (the array submitted
/// held, so which one is certain), the merge refused while that shard is missing, the task
/// run again alone with the same `--shard` (`SWEEP_SHARDS`), then
/// `deploy/slurm/sweep-merge.sbatch`: `cases.csv` byte-identical to the unsharded sweep.
#[test]
fn the_slurm_job_array_and_its_merge_give_the_unsharded_sweep() {
    if !can_run("the sweep on a one-node Slurm", slurm_missing()) {
        return;
    }
    let dir = scratch("slurm-sweep");
    let reference = dir.join("reference");
    let o = Command::new(plant_bin())
        .args(["sweep", "--spec", "quick", "--jobs", "1", "--out"])
        .arg(&reference)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let started = Instant::now();
    let cluster = Cluster::start();
    eprintln!(
        "slurm: the one-node cluster up in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let out = dir.join("sweep");
    let exports = |extra: &str| {
        format!(
            "--export=ALL,SWEEP_SPEC=quick,SWEEP_OUT={},PLANT={}{extra}",
            out.display(),
            plant_bin().display()
        )
    };
    let script = |name: &str| repo().join("deploy/slurm").join(name);
    let sbatch = |args: &[&str], file: &str| {
        let mut cmd = cluster.client("sbatch");
        // The node has the machine's cores; the file asks 4 a task for a real cluster.
        cmd.args(["--parsable", "--wait", "--cpus-per-task=1"])
            .arg(format!("--output={}/slurm-%A_%a.out", dir.display()))
            .args(args)
            .arg(script(file))
            .current_dir(&dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        cmd
    };

    // The array, held; its second task cancelled before it runs; the rest released.
    let mut array = Reaped(
        sbatch(&["--hold", "--array=0-2", &exports("")], "sweep-array.sbatch")
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    BufReader::new(array.0.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    let job = line.trim().to_string();
    assert!(
        !job.is_empty() && job.chars().all(|c| c.is_ascii_digit()),
        "sbatch --parsable: {line:?}"
    );
    let cancelled = format!("{job}_1");
    let o = cluster.client("scancel").arg(&cancelled).output().unwrap();
    assert!(o.status.success(), "scancel {cancelled}: {}", text(&o));
    // Asked at once: Slurm forgets an ended job after MinJobAge (4 s here).
    // Asked at once (Slurm forgets an ended job after MinJobAge, 4 s here): a task of a
    // pending array cancelled leaves the array's task list, never having run.
    assert_eq!(
        cluster.field(&job, "ArrayTaskId").as_deref(),
        Some("0,2"),
        "{}",
        cluster.logs()
    );
    let o = cluster
        .client("scontrol")
        .args(["release", &job])
        .output()
        .unwrap();
    assert!(o.status.success(), "scontrol release {job}: {}", text(&o));
    let status = array.0.wait().unwrap();
    // What Slurm still remembers of the tasks (an ended one for MinJobAge): for the log.
    let states: Vec<_> = (0..3).map(|i| cluster.state(&format!("{job}_{i}"))).collect();
    eprintln!("slurm: array job {job}: sbatch --wait {status}; tasks {states:?}");
    // Its status says nothing of the sweep: a task cancelled before it ran has left the
    // array, which then ends well (Slurm 22.05 gives 0). The merge is the check.
    assert!(
        status.code().is_some(),
        "sbatch --wait ended on a signal: {status}"
    );
    for i in [0, 2] {
        let shard = out.join(format!("shard-{i}"));
        assert!(shard.join("cases.csv").is_file(), "task {i}: {}", cluster.logs());
        assert!(!shard.join("missing.txt").exists(), "task {i} finished its slice");
    }
    assert!(!out.join("shard-1").exists(), "the cancelled task never ran");

    // The merge refuses two slices of three.
    let o = merge(&out, &dir.join("partial"));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!dir.join("partial/cases.csv").exists());
    eprintln!("slurm: merge of shards 1 and 3 of 3 refused: {}", text(&o).trim());

    // The cancelled task again, alone, with the same shard: 2/3 (the array of one says 1).
    let o = sbatch(&["--array=1", &exports(",SWEEP_SHARDS=3")], "sweep-array.sbatch")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the task again: {}{}",
        text(&o),
        cluster.logs()
    );
    let again = String::from_utf8_lossy(&o.stdout).trim().to_string();
    eprintln!(
        "slurm: task 1 again as job {again}: {:?}",
        cluster.state(&format!("{again}_1"))
    );
    let m = std::fs::read_to_string(out.join("shard-1/manifest.json")).unwrap();
    assert!(m.contains("\"shard\""), "{m}");

    // The merge job: exactly the unsharded sweep.
    let o = sbatch(&[&exports("")], "sweep-merge.sbatch").output().unwrap();
    let merge_job = String::from_utf8_lossy(&o.stdout).trim().to_string();
    assert!(
        o.status.success(),
        "the merge job {merge_job}: {}{}",
        text(&o),
        cluster.logs()
    );
    eprintln!("slurm: merge job {merge_job}: {:?}", cluster.state(&merge_job));
    assert_eq!(
        std::fs::read(out.join("quick/cases.csv")).unwrap(),
        std::fs::read(reference.join("cases.csv")).unwrap(),
        "the merged sweep is the unsharded one"
    );
    eprintln!(
        "slurm: merged cases.csv byte-identical to the unsharded sweep; {:.1} s in all",
        started.elapsed().as_secs_f64()
    );
}

/// `deploy/k8s/sweep-job.yaml` against the Kubernetes Job schema (`kubernetes-validate
/// --strict`: an unknown field is an error), and a copy with a misspelt field refused, so
/// the check can fail.
#[test]
fn the_kubernetes_job_matches_the_job_schema() {
    let found = Command::new("python3")
        .args(["-c", "import kubernetes_validate"])
        .output()
        .is_ok_and(|o| o.status.success());
    let missing = (!found).then(|| {
        "python3 with kubernetes_validate not found (python3 -m pip install kubernetes-validate)".to_string()
    });
    if !can_run("the Kubernetes Job schema", missing) {
        return;
    }
    let validate = |file: &Path| {
        Command::new("python3")
            .args(["-m", "kubernetes_validate", "--strict"])
            .arg(file)
            .output()
            .unwrap()
    };
    let manifest = repo().join("deploy/k8s/sweep-job.yaml");
    let o = validate(&manifest);
    assert!(o.status.success(), "{}", text(&o));
    let dir = scratch("k8s-schema");
    let bad = dir.join("bad.yaml");
    let yaml = std::fs::read_to_string(&manifest).unwrap();
    assert!(yaml.contains("completions: 16"));
    std::fs::write(&bad, yaml.replace("completions: 16", "completion: 16")).unwrap();
    let o = validate(&bad);
    assert!(!o.status.success(), "a misspelt field passed: {}", text(&o));
}
