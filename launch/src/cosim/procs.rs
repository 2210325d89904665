//! The child processes of a run: found next to the `sa2co` binary, pinned, tied to the
//! launcher's life, stopped in order.

use anyhow::{bail, Context, Result};
use sa2co_ipc::Role;
use std::collections::BTreeMap;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long a process may take to leave after SIGTERM before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(3);

/// The processes this binary can be as well: started through a link of one of these names, it is
/// that process (`cargo install --path launch` installs only `sa2co`).
const PROCESSES: &[&str] = &[
    "sa2co-sim",
    "sa2co-solver",
    "sa2co-guard",
    "sa2co-agent",
    #[cfg(feature = "train")]
    "sa2co-guard-learn",
    #[cfg(feature = "train")]
    "sa2co-agent-learn",
];

/// The process this binary was started as (by the name it was started under), if any.
pub fn started_as() -> Option<&'static str> {
    let argv0 = std::env::args_os().next()?;
    let name = Path::new(&argv0).file_name()?.to_str()?;
    PROCESSES.iter().copied().find(|&p| p == name)
}

/// Runs the process [`started_as`] named.
pub fn be(name: &str) -> Result<()> {
    match name {
        "sa2co-sim" => {
            if sa2co_sim::process::main() != std::process::ExitCode::SUCCESS {
                // It has said why.
                std::process::exit(1);
            }
            Ok(())
        }
        "sa2co-solver" => sa2co_solver::process::main(),
        "sa2co-guard" => sa2co_guard::process::main("sa2co-guard", None),
        "sa2co-agent" => sa2co_agent::process::main(),
        #[cfg(feature = "train")]
        "sa2co-guard-learn" => sa2co_learn::process::main_guard(),
        #[cfg(feature = "train")]
        "sa2co-agent-learn" => sa2co_learn::process::main(),
        _ => bail!("sa2co cannot be {name}"),
    }
}

/// The program of this release that `name` means: `sa2co` itself or one of its processes
/// ([`sibling`]); what a node runs when a launcher names one.
#[cfg(feature = "hosts")]
pub fn own_program(name: &str) -> Result<PathBuf> {
    if name == "sa2co" {
        return std::env::current_exe().context("locating the sa2co binary");
    }
    anyhow::ensure!(PROCESSES.contains(&name), "{name}: not a program of sa2co's (a program of another host's is given by its path)");
    sibling(name)
}

/// A process binary next to the running `sa2co` (cargo puts all workspace binaries together), or,
/// when it is not there (an installed `sa2co`), a link of its name to this binary.
pub fn sibling(name: &str) -> Result<PathBuf> {
    let me = std::env::current_exe().context("locating the sa2co binary")?;
    let p = me.with_file_name(name);
    if p.is_file() {
        return Ok(p);
    }
    if PROCESSES.contains(&name) {
        return link_to(&me, name);
    }
    bail!("{name} not found next to {} (build every process: cargo build --release --workspace --bins)", me.display())
}

/// `<temp>/sa2co-<uid>/<hash of this binary's path>/<name>`, a link to `me`, made when missing or
/// stale. The folders are this user's only (0700, checked), so nobody else can swap a link.
fn link_to(me: &Path, name: &str) -> Result<PathBuf> {
    use std::hash::{Hash, Hasher};
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    // SAFETY: getuid has no arguments and cannot fail.
    let uid = unsafe { libc::getuid() };
    let mut h = std::collections::hash_map::DefaultHasher::new();
    me.hash(&mut h);
    let user = std::env::temp_dir().join(format!("sa2co-{uid}"));
    let dir = user.join(format!("{:016x}", h.finish()));
    std::fs::DirBuilder::new().mode(0o700).recursive(true).create(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for d in [&user, &dir] {
        let m = std::fs::symlink_metadata(d).with_context(|| format!("reading {}", d.display()))?;
        if !m.is_dir() || m.uid() != uid || m.mode() & 0o077 != 0 {
            bail!("{}: not a folder of this user's alone (mode 0700), so the process links are not made there", d.display());
        }
    }
    let link = dir.join(name);
    if std::fs::read_link(&link).ok().as_deref() != Some(me) {
        // A link made, so a folder for a new binary, maybe: the time to sweep the old ones.
        remove_stale(&user, &dir);
        let tmp = dir.join(format!(".{name}.{}", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(me, &tmp).with_context(|| format!("linking {} to {}", tmp.display(), me.display()))?;
        std::fs::rename(&tmp, &link).with_context(|| format!("moving the link into {}", link.display()))?;
    }
    Ok(link)
}

/// Removes the link folders under `user` (but `keep`) whose links lead nowhere: those of a
/// binary since removed or rebuilt elsewhere. Only links and the folders they leave empty go.
fn remove_stale(user: &Path, keep: &Path) {
    let Ok(folders) = std::fs::read_dir(user) else { return };
    for d in folders.flatten().map(|e| e.path()).filter(|d| d != keep && d.is_dir()) {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        let links: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
        let dangling = |l: &PathBuf| std::fs::symlink_metadata(l).is_ok_and(|m| m.file_type().is_symlink()) && !l.exists();
        if !links.is_empty() && links.iter().all(dangling) {
            for l in &links {
                let _ = std::fs::remove_file(l);
            }
            let _ = std::fs::remove_dir(&d);
        }
    }
}

/// `--cores sim=0,agent=0,guard=0,solver=1`: the core each process is pinned to (`unpinned`:
/// none).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Cores(pub BTreeMap<&'static str, usize>);

impl Cores {
    /// The placement of a run without `--cores`. The chain is sequential (state → agent →
    /// guard → sim, one process awake at a time), so sim, agent and guard share the core the
    /// launcher runs on and every hop's wake-up stays on it; the solver, asked only on a
    /// fallback and then for milliseconds, goes to another core when there is one. Measured
    /// (README, "Placement"): end-to-end p50 about 20 µs so, 19–72 µs unpinned (a wake-up that
    /// crosses cores costs about 25 µs a hop). Spinning processes each need a core: unpinned.
    pub fn default_chain(spin: bool) -> Self {
        let allowed: Vec<usize> = core_affinity::get_core_ids().unwrap_or_default().into_iter().map(|c| c.id).collect();
        if spin || allowed.is_empty() {
            return Cores::default();
        }
        // SAFETY: sched_getcpu has no arguments and no side effects.
        let here = usize::try_from(unsafe { libc::sched_getcpu() }).ok().filter(|c| allowed.contains(c)).unwrap_or(allowed[0]);
        let solver = allowed.iter().copied().find(|&c| c != here).unwrap_or(here);
        Cores([(Role::Sim, here), (Role::Agent, here), (Role::Guard, here), (Role::Solver, solver)].into_iter().map(|(r, c)| (r.name(), c)).collect())
    }
}

impl FromStr for Cores {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let available: Vec<usize> = core_affinity::get_core_ids().unwrap_or_default().into_iter().map(|c| c.id).collect();
        let mut m = BTreeMap::new();
        if s.trim() == "unpinned" {
            return Ok(Cores(m));
        }
        for item in s.split(',').filter(|x| !x.trim().is_empty()) {
            let (role, core) = item.split_once('=').ok_or_else(|| format!("'{item}': expected ROLE=CORE"))?;
            let role = [Role::Sim, Role::Agent, Role::Guard, Role::Solver]
                .into_iter()
                .map(Role::name)
                .find(|n| *n == role.trim())
                .ok_or_else(|| format!("'{item}': the processes are sim, agent, guard and solver"))?;
            let core: usize = core.trim().parse().map_err(|_| format!("'{item}': core must be a number"))?;
            if !available.contains(&core) {
                return Err(format!("'{item}': core {core} is not available to this process (cores {available:?})"));
            }
            m.insert(role, core);
        }
        Ok(Cores(m))
    }
}

impl Cores {
    pub fn of(&self, role: Role) -> Option<usize> {
        self.0.get(role.name()).copied()
    }
}

/// One child and what it is.
pub struct Proc {
    pub role: Role,
    pub generation: u32,
    pub child: Child,
    /// When the kernel announced its exit (CLOCK_MONOTONIC ns; 0 before), stamped by a thread
    /// that waits on its pidfd: a death is known when it happens, not at the next look.
    exited_ns: Arc<AtomicU64>,
}

impl Proc {
    fn new(role: Role, generation: u32, child: Child) -> Proc {
        let exited_ns = watch_exit(child.id());
        Proc { role, generation, child, exited_ns }
    }
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
    /// Whether the kernel has it stopped (SIGSTOP, or a tracer): the state field of
    /// `/proc/PID/stat`, after the command name's closing parenthesis.
    pub fn stopped(&self) -> bool {
        std::fs::read_to_string(format!("/proc/{}/stat", self.pid()))
            .ok()
            .and_then(|s| s.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next()))
            .is_some_and(|c| c == 'T' || c == 't')
    }
    /// When its exit was seen, if the pidfd watch saw it (it may lose the race with `waitpid`).
    pub fn exited_ns(&self) -> Option<u64> {
        Some(self.exited_ns.load(Ordering::Acquire)).filter(|&t| t > 0)
    }
    pub fn label(&self) -> String {
        match self.role {
            Role::Agent => format!("agent (generation {}, pid {})", self.generation, self.pid()),
            r => format!("{} (pid {})", r.name(), self.pid()),
        }
    }
}

/// Roles started on another host (several hosts, `hosts.rs`): the command prefix that starts a
/// process there (`ip netns exec … exe args…`, `sa2co remote-exec … -- exe args…`), and whether
/// sa2co's own programs go by name, for a node that runs its own release's, or by path, for a
/// namespace of this machine. No roles: every role runs here.
pub struct Elsewhere {
    pub roles: Vec<Role>,
    pub prefix: Vec<String>,
    pub by_name: bool,
}

impl Elsewhere {
    /// Every role on this host.
    pub const NOWHERE: Elsewhere = Elsewhere { roles: Vec::new(), prefix: Vec::new(), by_name: false };
}

static ELSEWHERE: std::sync::Mutex<Elsewhere> = std::sync::Mutex::new(Elsewhere::NOWHERE);

/// From now on, the roles of `e` are started through its prefix (first and restarts alike).
pub fn place_elsewhere(e: Elsewhere) {
    *ELSEWHERE.lock().expect("not poisoned") = e;
}

/// Starts `exe args…` in its own process group (a terminal's Ctrl-C reaches only the launcher,
/// which stops the processes in order), with SIGTERM on the launcher's death and, when given,
/// pinned to one core.
pub fn spawn(role: Role, generation: u32, exe: &Path, args: &[String], core: Option<usize>) -> Result<Proc> {
    let mut cmd = {
        let e = ELSEWHERE.lock().expect("not poisoned");
        if e.roles.contains(&role) && !e.prefix.is_empty() {
            let mut c = Command::new(&e.prefix[0]);
            c.args(&e.prefix[1..]);
            match exe.file_name().and_then(|n| n.to_str()).filter(|n| e.by_name && PROCESSES.contains(n)) {
                Some(name) => c.arg(name),
                None => c.arg(exe),
            };
            c
        } else {
            Command::new(exe)
        }
    };
    cmd.args(args).stdin(Stdio::null()).process_group(0);
    // SAFETY: between fork and exec this calls only async-signal-safe functions (prctl,
    // getppid, sched_setaffinity through core_affinity, which builds its CPU set on the stack).
    let parent = std::process::id() as libc::pid_t;
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 || libc::getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            if let Some(id) = core {
                if !core_affinity::set_for_current(core_affinity::CoreId { id }) {
                    return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
                }
            }
            Ok(())
        });
    }
    let child = cmd.spawn().with_context(|| format!("starting {} ({})", exe.display(), role.name()))?;
    Ok(Proc::new(role, generation, child))
}

/// A thread that blocks on the child's pidfd (readable once it has exited) and stamps the time.
/// Without pidfds (Linux before 5.3) the stamp stays 0 and the run loop's `waitpid` tells.
fn watch_exit(pid: u32) -> Arc<AtomicU64> {
    let stamp = Arc::new(AtomicU64::new(0));
    // SAFETY: pidfd_open takes a pid and flags; the pid is our child, not yet reaped.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) };
    let Ok(fd) = RawFd::try_from(fd) else { return stamp };
    if fd < 0 {
        return stamp;
    }
    // SAFETY: a new descriptor that nothing else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    let s = stamp.clone();
    let watch = move || {
        let mut p = libc::pollfd { fd: fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd; no timeout.
        while unsafe { libc::poll(&mut p, 1, -1) } < 0 {
            if std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
                return;
            }
        }
        s.store(sa2co_ipc::now_ns(), Ordering::Release);
    };
    // Without a thread the loop's `waitpid` still tells, a little later.
    let _ = std::thread::Builder::new().name(format!("exit of {pid}")).stack_size(64 * 1024).spawn(watch);
    stamp
}

pub fn describe(s: ExitStatus) -> String {
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => s.to_string(),
    }
}

/// SIGTERM, then SIGKILL after [`STOP_GRACE`]; always reaps. Returns how it ended.
pub fn stop(p: &mut Proc) -> String {
    if let Ok(Some(s)) = p.child.try_wait() {
        return describe(s);
    }
    // SAFETY: the pid is our own unreaped child, so it cannot have been reused.
    unsafe { libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM) };
    let t0 = Instant::now();
    while t0.elapsed() < STOP_GRACE {
        if let Ok(Some(s)) = p.child.try_wait() {
            return describe(s);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = p.child.kill();
    p.child.wait().map(|s| format!("{} after SIGKILL", describe(s))).unwrap_or_else(|e| e.to_string())
}

/// Every process of a run; whatever is still running when this is dropped is stopped.
#[derive(Default)]
pub struct Procs(pub Vec<Proc>);

impl Procs {
    /// Stops the processes of `role` (all generations).
    pub fn stop_role(&mut self, role: Role) {
        for p in self.0.iter_mut().filter(|p| p.role == role) {
            stop(p);
        }
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for p in &mut self.0 {
            stop(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exit_is_stamped_from_the_pidfd_between_the_start_and_the_reaping() {
        let before = sa2co_ipc::now_ns();
        let mut p = spawn(Role::Solver, 0, Path::new("/bin/sh"), &["-c".into(), "exit 3".into()], None).unwrap();
        let status = loop {
            if let Some(s) = p.child.try_wait().unwrap() {
                break s;
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        let reaped = sa2co_ipc::now_ns();
        assert_eq!(status.code(), Some(3));
        // The watch and `waitpid` race; the watch's stamp follows within its wake-up.
        let t0 = Instant::now();
        while p.exited_ns().is_none() && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(1));
        }
        let stamp = p.exited_ns().expect("the pidfd watch saw the exit");
        assert!(before < stamp && stamp <= sa2co_ipc::now_ns(), "{before} < {stamp}");
        assert!(stamp < reaped + 1_000_000_000, "stamped {} ms after the reaping", (stamp - reaped) / 1_000_000);
    }

    #[test]
    fn link_folders_of_binaries_gone_are_removed_and_the_others_kept() {
        let user = tempfile::tempdir().unwrap();
        let [gone, live, mine, other] = ["a", "b", "c", "d"].map(|d| user.path().join(d));
        let binary = user.path().join("sa2co");
        std::fs::write(&binary, b"").unwrap();
        for d in [&gone, &live, &mine, &other] {
            std::fs::create_dir(d).unwrap();
        }
        for n in ["sa2co-agent", "sa2co-guard"] {
            std::os::unix::fs::symlink(user.path().join("removed/sa2co"), gone.join(n)).unwrap();
            std::os::unix::fs::symlink(&binary, live.join(n)).unwrap();
            std::os::unix::fs::symlink(user.path().join("removed/sa2co"), mine.join(n)).unwrap();
        }
        // Not a link folder: a file that is not a link is never touched.
        std::fs::write(other.join("notes"), b"").unwrap();
        remove_stale(user.path(), &mine);
        assert!(!gone.exists(), "the dangling links' folder was removed");
        assert!(live.join("sa2co-agent").exists() && mine.join("sa2co-guard").is_symlink() && other.join("notes").exists());
    }

    #[test]
    fn cores_parse_and_name_what_is_wrong() {
        let c: Cores = "sim=0,agent=0".parse().unwrap();
        assert_eq!(c.of(Role::Sim), Some(0));
        assert_eq!(c.of(Role::Solver), None);
        assert!("gpu=0".parse::<Cores>().unwrap_err().contains("sim, agent, guard and solver"));
        assert!("sim=x".parse::<Cores>().unwrap_err().contains("number"));
        assert!("sim=4096".parse::<Cores>().unwrap_err().contains("not available"));
        assert_eq!("unpinned".parse::<Cores>().unwrap(), Cores::default());
    }

    #[test]
    fn the_default_keeps_the_chain_on_one_allowed_core() {
        let allowed: Vec<usize> = core_affinity::get_core_ids().unwrap_or_default().into_iter().map(|c| c.id).collect();
        assert_eq!(Cores::default_chain(true), Cores::default(), "spinning processes are not pinned");
        let c = Cores::default_chain(false);
        let chain = c.of(Role::Sim).expect("the simulator is pinned");
        assert!(allowed.contains(&chain));
        assert_eq!((c.of(Role::Agent), c.of(Role::Guard)), (Some(chain), Some(chain)));
        let solver = c.of(Role::Solver).expect("the solver is pinned");
        assert!(allowed.contains(&solver));
        assert_eq!(solver != chain, allowed.len() > 1, "the solver goes to another core when there is one");
    }
}
