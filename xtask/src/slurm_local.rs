//! `cargo xtask slurm-local up|down|status`: a single-node Slurm on this machine, from Debian's
//! `slurm-wlm` and `munge` packages (installed with apt when missing, as root), in a state
//! directory of its own: munged with its own key and socket, slurmctld and slurmd with a
//! generated `slurm.conf` (the node's CPUs and memory from `slurmd -C`, `proctrack/pgid`, no
//! accounting database). `down` stops exactly the daemons `up` started, by their pids.
//! Clients find the cluster through `SLURM_CONF=DIR/slurm.conf` (`DIR/env.sh` exports it).

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

use sa_run::write_atomic;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Action {
    Up,
    Down,
    Status,
}

#[derive(Args)]
pub struct SlurmLocalArgs {
    action: Action,
    /// The cluster's state directory [default: <workspace>/.slurm].
    #[arg(long, value_name = "DIR")]
    dir: Option<PathBuf>,
    /// slurmctld's port (slurmd takes the next one).
    #[arg(long, default_value_t = 16817)]
    port: u16,
}

/// The daemons `up` started.
#[derive(Debug, Serialize, Deserialize)]
struct Pids {
    munged: u32,
    slurmctld: u32,
    slurmd: u32,
}

const DAEMONS: [&str; 3] = ["munged", "slurmctld", "slurmd"];

fn find(program: &str) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    dirs.extend(["/usr/sbin", "/usr/bin", "/sbin"].map(PathBuf::from));
    dirs.into_iter()
        .map(|d| d.join(program))
        .find(|p| p.is_file())
}

fn alive(pid: u32, name: &str) -> bool {
    fs::read(format!("/proc/{pid}/cmdline"))
        .is_ok_and(|c| String::from_utf8_lossy(&c).contains(name))
}

fn run_ok(cmd: &mut Command, what: &str) -> Result<String> {
    let o = cmd.output().with_context(|| format!("cannot run {what}"))?;
    if !o.status.success() {
        bail!(
            "{what} failed ({}): {}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout).trim(),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

fn is_root() -> bool {
    run_ok(Command::new("id").arg("-u"), "id -u").is_ok_and(|u| u.trim() == "0")
}

/// Install `slurm-wlm` and `munge` with apt if a daemon is missing.
fn install() -> Result<()> {
    if DAEMONS.iter().all(|d| find(d).is_some()) && find("sbatch").is_some() {
        return Ok(());
    }
    if !is_root() || find("apt-get").is_none() {
        bail!(
            "Slurm is not installed (slurmctld, slurmd, munged, sbatch); install Debian's \
             packages as root: apt-get install slurm-wlm munge"
        );
    }
    eprintln!("slurm-local: installing slurm-wlm and munge with apt-get");
    run_ok(
        Command::new("apt-get").args(["update", "-qq"]),
        "apt-get update",
    )?;
    run_ok(
        Command::new("apt-get")
            .args(["install", "-y", "-qq", "slurm-wlm", "munge"])
            .env("DEBIAN_FRONTEND", "noninteractive"),
        "apt-get install slurm-wlm munge",
    )?;
    Ok(())
}

/// `NodeName`, `CPUs` and `RealMemory` of this machine, as `slurmd -C` sees it.
fn node_line() -> Result<String> {
    let slurmd = find("slurmd").context("slurmd is not installed")?;
    let out = run_ok(Command::new(slurmd).arg("-C"), "slurmd -C")?;
    let first = out.lines().next().unwrap_or_default();
    let field = |key: &str| {
        first
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")))
            .map(str::to_string)
    };
    match (field("NodeName"), field("CPUs"), field("RealMemory")) {
        (Some(n), Some(c), Some(m)) => Ok(format!("NodeName={n} CPUs={c} RealMemory={m}")),
        _ => bail!("cannot read the node from `slurmd -C`: {first}"),
    }
}

/// The cluster's `slurm.conf`. Both daemons are addressed at 127.0.0.1, so the machine's host
/// name need not resolve.
fn conf(dir: &Path, port: u16, node: &str) -> String {
    let d = dir.display();
    let host = node
        .split_whitespace()
        .next()
        .and_then(|n| n.strip_prefix("NodeName="))
        .unwrap_or("localhost");
    format!(
        "# Written by `cargo xtask slurm-local up`: a single-node cluster for tests and trials.\n\
         ClusterName=salocal\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={port}\nSlurmdPort={}\n\
         AuthType=auth/munge\nAuthInfo=socket={d}/munge/munge.socket.2\nCredType=cred/munge\n\
         SlurmUser=root\nSlurmdUser=root\n\
         StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
         SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
         SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
         ProctrackType=proctrack/pgid\nTaskPlugin=task/none\nMpiDefault=none\nReturnToService=2\n\
         SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
         JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
         JobCompType=jobcomp/none\nKillWait=30\nMinJobAge=300\n\
         {node} NodeAddr=127.0.0.1 State=UNKNOWN\n\
         PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
        port + 1
    )
}

fn read_pid(path: &Path, timeout: Duration) -> Result<u32> {
    let t = Instant::now();
    loop {
        if let Ok(text) = fs::read_to_string(path)
            && let Ok(pid) = text.trim().parse()
        {
            return Ok(pid);
        }
        if t.elapsed() > timeout {
            bail!(
                "{} did not appear: the daemon did not start (see its log)",
                path.display()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn up(dir: &Path, port: u16) -> Result<()> {
    let pids_path = dir.join("pids.json");
    if let Some(p) = read_pids(dir)
        && alive(p.slurmctld, "slurmctld")
        && alive(p.slurmd, "slurmd")
    {
        println!("slurm-local: already up in {}", dir.display());
        return print_env(dir);
    }
    install()?;
    if !is_root() {
        bail!(
            "slurm-local needs root: it runs slurmctld and slurmd as SlurmUser=root (run it as \
             root, or use a real cluster)"
        );
    }
    for sub in ["munge", "state", "spool", "log"] {
        fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
    }
    let munge = dir.join("munge");
    fs::set_permissions(&munge, fs::Permissions::from_mode(0o700))?;
    let key = munge.join("munge.key");
    if !key.exists() {
        let mut bytes = vec![0u8; 1024];
        use std::io::Read;
        fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
        fs::write(&key, &bytes).with_context(|| format!("cannot write {}", key.display()))?;
    }
    fs::set_permissions(&key, fs::Permissions::from_mode(0o600))?;
    let conf_path = dir.join("slurm.conf");
    write_atomic(&conf_path, conf(dir, port, &node_line()?).as_bytes())?;
    for f in ["munge/munged.pid", "slurmctld.pid", "slurmd.pid"] {
        let _ = fs::remove_file(dir.join(f));
    }
    let d = |p: &str| dir.join(p).display().to_string();
    run_ok(
        Command::new(find("munged").context("munged is not installed")?).args([
            "--force".to_string(),
            format!("--socket={}", d("munge/munge.socket.2")),
            format!("--key-file={}", key.display()),
            format!("--log-file={}", d("log/munged.log")),
            format!("--pid-file={}", d("munge/munged.pid")),
            format!("--seed-file={}", d("munge/munged.seed")),
        ]),
        "munged",
    )?;
    let munged = read_pid(&dir.join("munge/munged.pid"), Duration::from_secs(10))?;
    for daemon in ["slurmctld", "slurmd"] {
        run_ok(
            Command::new(find(daemon).with_context(|| format!("{daemon} is not installed"))?)
                .arg("-f")
                .arg(&conf_path),
            daemon,
        )?;
    }
    let slurmctld = read_pid(&dir.join("slurmctld.pid"), Duration::from_secs(20))?;
    let slurmd = read_pid(&dir.join("slurmd.pid"), Duration::from_secs(20))?;
    let pids = Pids {
        munged,
        slurmctld,
        slurmd,
    };
    write_atomic(&pids_path, serde_json::to_string(&pids)?.as_bytes())?;
    // Ready when the node is idle.
    let t = Instant::now();
    loop {
        let state = Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .env("SLURM_CONF", &conf_path)
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        if state.starts_with("idle") || state.starts_with("mix") {
            break;
        }
        if t.elapsed() > Duration::from_secs(30) {
            bail!(
                "the node did not become idle in 30 s (sinfo says `{state}`); see {}",
                dir.join("log").display()
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    write_atomic(
        &dir.join("env.sh"),
        format!("export SLURM_CONF={}\n", conf_path.display()).as_bytes(),
    )?;
    println!(
        "slurm-local: up in {} (munged {munged}, slurmctld {slurmctld}, slurmd {slurmd})",
        dir.display()
    );
    print_env(dir)
}

fn print_env(dir: &Path) -> Result<()> {
    println!("export SLURM_CONF={}", dir.join("slurm.conf").display());
    Ok(())
}

fn read_pids(dir: &Path) -> Option<Pids> {
    serde_json::from_str(&fs::read_to_string(dir.join("pids.json")).ok()?).ok()
}

fn down(dir: &Path) -> Result<()> {
    let Some(p) = read_pids(dir) else {
        println!("slurm-local: nothing started in {}", dir.display());
        return Ok(());
    };
    // slurmd first, munged last (the others authenticate through it).
    for (pid, name) in [
        (p.slurmd, "slurmd"),
        (p.slurmctld, "slurmctld"),
        (p.munged, "munged"),
    ] {
        if !alive(pid, name) {
            continue;
        }
        let _ = Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status();
        let t = Instant::now();
        while alive(pid, name) && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(50));
        }
        if alive(pid, name) {
            let _ = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status();
        }
        println!("slurm-local: stopped {name} ({pid})");
    }
    fs::remove_file(dir.join("pids.json"))
        .with_context(|| format!("cannot remove {}", dir.join("pids.json").display()))
}

pub fn run(args: SlurmLocalArgs) -> Result<()> {
    let dir = match args.dir {
        Some(d) => std::path::absolute(&d)?,
        None => crate::sa_bin::workspace_root().join(".slurm"),
    };
    match args.action {
        Action::Up => up(&dir, args.port),
        Action::Down => down(&dir),
        Action::Status => {
            match read_pids(&dir) {
                Some(p) => {
                    for (pid, name) in [
                        (p.munged, "munged"),
                        (p.slurmctld, "slurmctld"),
                        (p.slurmd, "slurmd"),
                    ] {
                        let state = if alive(pid, name) { "running" } else { "dead" };
                        println!("{name} {pid} {state}");
                    }
                }
                None => println!("slurm-local: not started in {}", dir.display()),
            }
            Ok(())
        }
    }
}
