//! Zenoh transport (DESIGN §6): a peer session on the given endpoints with multicast scouting off, one
//! liveliness token per role (`atp/<run-id>/alive/<role>`), `CongestionControl::Block` publishers, and a
//! start barrier that waits for every role's token and for this participant's publishers to be matched —
//! no sleeps. Losing a peer's token before the run has finished is an error naming the peer.
//!
//! Topology: the recorder listens on the run's endpoint; every other process connects to it and listens
//! on an ephemeral loopback port of its own, which gossip scouting passes to the others so that peers
//! connect directly (Zenoh's peer-to-peer routing expects a full mesh).

use crate::{BusError, Transport};
use schemas::{Role, Topic};
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// How long a peer's liveliness token may be absent before the peer counts as lost. While peers mesh up
/// (gossip), Zenoh may close a duplicate link between two peers and move their declarations to the other
/// one: the token is then undeclared and redeclared at once. A crashed process stays absent.
pub const LOSS_GRACE: Duration = Duration::from_millis(1000);

enum Event {
    Msg(Topic, Vec<u8>),
    Alive(Role),
    Lost(Role),
}

/// How to open a session.
#[derive(Debug, Clone)]
pub struct ZenohOptions {
    /// Run id: the key prefix `atp/<run-id>/`.
    pub run_id: String,
    /// This participant's role.
    pub role: Role,
    /// Endpoints to listen on (e.g. `tcp/127.0.0.1:7447`; `tcp/127.0.0.1:0` for an ephemeral port).
    pub listen: Vec<String>,
    /// Endpoints to connect to (retried until the start barrier's timeout).
    pub connect: Vec<String>,
    /// Topics to subscribe to (`None`: every topic of the run — the recorder).
    pub inputs: Option<Vec<Topic>>,
    /// Topics to publish.
    pub outputs: Vec<Topic>,
    /// Also declare the liveliness token (false for observers such as the supervisor).
    pub declare_token: bool,
    /// Zenoh link lease: a peer that sends nothing (not even Zenoh's keep-alives, which its runtime
    /// threads send while the participant computes) for this long is disconnected, its token lost, and
    /// the others stop with [`BusError::PeerLost`] after [`LOSS_GRACE`]. `None`: Zenoh's default, 10 s.
    pub lease: Option<Duration>,
    /// Through a router (`atp router`): a Zenoh client session that connects to `connect` only and
    /// listens on nothing, so every message passes the router (and its access control). `false`: the
    /// loopback peer mesh above.
    pub via_router: bool,
    /// The run's credentials for a router with access control (`atp router --credentials`): user name
    /// and password (Zenoh's usrpwd authentication). `None`: no authentication.
    pub credentials: Option<(String, String)>,
}

/// How long a session through a router tries to reach it (and to pass its authentication) before
/// [`ZenohTransport::open`] fails.
pub const ROUTER_CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// A participant's Zenoh session.
pub struct ZenohTransport {
    role: Role,
    run_id: String,
    _session: Session,
    publishers: HashMap<Topic, Publisher<'static>>,
    _subscribers: Vec<Subscriber<()>>,
    _token: Option<LivelinessToken>,
    rx: Receiver<Event>,
    pending: VecDeque<(Topic, Vec<u8>)>,
    alive: HashSet<Role>,
    /// Roles whose token disappeared, and when: lost for good once absent for [`LOSS_GRACE`].
    lost_since: HashMap<Role, Instant>,
    finished: bool,
    /// Publishers the start barrier waits to be matched: the outputs and `ctl/done` (diagnostics are
    /// best-effort observers' business).
    must_match: Vec<Topic>,
}

fn zerr(role: Role, e: impl std::fmt::Display) -> BusError {
    BusError::Transport {
        role,
        reason: e.to_string(),
    }
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

fn json_str(v: &str) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "\"\"".into())
}

/// A Zenoh router (`atp router`): listens on `listen`, routes between the sessions that connect to it.
/// With `credentials` — a file of `run-id:password` lines, Zenoh's usrpwd dictionary — every session
/// must authenticate as one of those users, and access control (default deny) lets user `X` declare,
/// publish and receive on `atp/X/**` only: a session of another run, or with no or a wrong password,
/// cannot publish into a run's keys nor see them.
pub fn open_router(
    listen: &[String],
    credentials: Option<&std::path::Path>,
) -> Result<Session, String> {
    let mut config = zenoh::Config::default();
    let mut sets = vec![
        ("mode", "\"router\"".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("listen/endpoints", json_list(listen)),
    ];
    if let Some(path) = credentials {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("--credentials {}: {e}", path.display()))?;
        let users =
            run_users(&text).map_err(|e| format!("--credentials {}: {e}", path.display()))?;
        sets.push((
            "transport/auth/usrpwd/dictionary_file",
            json_str(&path.display().to_string()),
        ));
        sets.push(("access_control", acl_config(&users)));
    }
    for (k, v) in sets {
        config
            .insert_json5(k, &v)
            .map_err(|e| format!("router config {k}: {e}"))?;
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| format!("cannot start the router: {e}"))
}

/// The run ids of a credentials file (`run-id:password` lines; blank lines and `#` comments skipped).
pub fn run_users(text: &str) -> Result<Vec<String>, String> {
    let mut users = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (u, p) = line
            .split_once(':')
            .ok_or_else(|| format!("line {}: expected run-id:password", i + 1))?;
        let ok = !u.is_empty()
            && u.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.');
        if !ok || p.is_empty() {
            return Err(format!(
                "line {}: expected run-id:password (run id of letters, digits, - _ .; a password)",
                i + 1
            ));
        }
        users.push(u.to_string());
    }
    if users.is_empty() {
        return Err("no run-id:password line".into());
    }
    Ok(users)
}

/// Zenoh's `access_control` section: default deny; user `X` may do everything on `atp/X/**`, both ways.
fn acl_config(users: &[String]) -> String {
    let messages = r#"["put","delete","declare_subscriber","query","declare_queryable","reply","liveliness_token","declare_liveliness_subscriber","liveliness_query"]"#;
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for u in users {
        rules.push(format!(
            r#"{{"id":"run-{u}","messages":{messages},"flows":["ingress","egress"],"permission":"allow","key_exprs":["atp/{u}/**"]}}"#
        ));
        subjects.push(format!(r#"{{"id":"user-{u}","usernames":["{u}"]}}"#));
        policies.push(format!(
            r#"{{"rules":["run-{u}"],"subjects":["user-{u}"]}}"#
        ));
    }
    format!(
        r#"{{"enabled":true,"default_permission":"deny","rules":[{}],"subjects":[{}],"policies":[{}]}}"#,
        rules.join(","),
        subjects.join(","),
        policies.join(",")
    )
}

impl ZenohTransport {
    /// Opens the session, declares subscribers, publishers and then the liveliness token (in that
    /// order, so a peer that sees the token also sees the subscriptions).
    pub fn open(opts: &ZenohOptions) -> Result<ZenohTransport, BusError> {
        let role = opts.role;
        let mut config = zenoh::Config::default();
        let sets = if opts.via_router {
            vec![
                ("mode", "\"client\"".to_string()),
                ("scouting/multicast/enabled", "false".to_string()),
                ("connect/endpoints", json_list(&opts.connect)),
                (
                    "connect/timeout_ms",
                    ROUTER_CONNECT_TIMEOUT.as_millis().to_string(),
                ),
                ("connect/exit_on_failure", "true".to_string()),
            ]
        } else {
            vec![
                ("mode", "\"peer\"".to_string()),
                ("scouting/multicast/enabled", "false".to_string()),
                ("scouting/gossip/enabled", "true".to_string()),
                ("listen/endpoints", json_list(&opts.listen)),
                ("connect/endpoints", json_list(&opts.connect)),
                ("connect/timeout_ms", "-1".to_string()),
                ("connect/exit_on_failure", "false".to_string()),
            ]
        };
        let auth = opts.credentials.iter().flat_map(|(u, p)| {
            [
                ("transport/auth/usrpwd/user", json_str(u)),
                ("transport/auth/usrpwd/password", json_str(p)),
            ]
        });
        let lease = opts.lease.map(|l| {
            (
                "transport/link/tx/lease",
                (l.as_millis().max(100) as u64).to_string(),
            )
        });
        for (k, v) in sets.into_iter().chain(lease).chain(auth) {
            config
                .insert_json5(k, &v)
                .map_err(|e| zerr(role, format!("config {k}: {e}")))?;
        }
        let session = zenoh::open(config).wait().map_err(|e| {
            if opts.via_router {
                zerr(
                    role,
                    format!(
                        "cannot open a session through the router at {}: not reached within {} s, or it refused this session's credentials (ATP_RUN_PASSWORD)",
                        opts.connect.join(", "),
                        ROUTER_CONNECT_TIMEOUT.as_secs()
                    ),
                )
            } else {
                zerr(role, format!("cannot open session: {e}"))
            }
        })?;
        let (tx, rx) = channel();
        let mut subscribers = Vec::new();
        let run_prefix = format!("atp/{}/", opts.run_id);
        match &opts.inputs {
            Some(topics) => {
                for &t in topics.iter().chain([Topic::CtlFinish].iter()) {
                    let tx = tx.clone();
                    let s = session
                        .declare_subscriber(t.key(&opts.run_id))
                        .callback(move |s| {
                            let _ = tx.send(Event::Msg(t, s.payload().to_bytes().into_owned()));
                        })
                        .wait()
                        .map_err(|e| zerr(role, e))?;
                    subscribers.push(s);
                }
            }
            None => {
                let tx = tx.clone();
                let prefix = run_prefix.clone();
                let s = session
                    .declare_subscriber(format!("atp/{}/**", opts.run_id))
                    .callback(move |s| {
                        let key = s.key_expr().as_str();
                        if let Some(t) = key.strip_prefix(&prefix).and_then(Topic::from_path) {
                            let _ = tx.send(Event::Msg(t, s.payload().to_bytes().into_owned()));
                        }
                    })
                    .wait()
                    .map_err(|e| zerr(role, e))?;
                subscribers.push(s);
            }
        }
        let mut publishers = HashMap::new();
        for &t in opts
            .outputs
            .iter()
            .chain([Topic::Diag(role), Topic::CtlDone].iter())
        {
            let p = session
                .declare_publisher(t.key(&opts.run_id))
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(|e| zerr(role, e))?;
            publishers.insert(t, p);
        }
        let alive_prefix = format!("atp/{}/alive/", opts.run_id);
        let ltx = tx.clone();
        let lsub = session
            .liveliness()
            .declare_subscriber(format!("atp/{}/alive/*", opts.run_id))
            .history(true)
            .callback(move |s| {
                let Some(r) = s
                    .key_expr()
                    .as_str()
                    .strip_prefix(&alive_prefix)
                    .and_then(Role::from_name)
                else {
                    return;
                };
                let ev = match s.kind() {
                    SampleKind::Put => Event::Alive(r),
                    SampleKind::Delete => Event::Lost(r),
                };
                let _ = ltx.send(ev);
            })
            .wait()
            .map_err(|e| zerr(role, e))?;
        subscribers.push(lsub);
        let token = if opts.declare_token {
            Some(
                session
                    .liveliness()
                    .declare_token(format!("atp/{}/alive/{}", opts.run_id, role.name()))
                    .wait()
                    .map_err(|e| zerr(role, e))?,
            )
        } else {
            None
        };
        Ok(ZenohTransport {
            role,
            run_id: opts.run_id.clone(),
            _session: session,
            publishers,
            _subscribers: subscribers,
            _token: token,
            rx,
            pending: VecDeque::new(),
            alive: HashSet::new(),
            lost_since: HashMap::new(),
            finished: false,
            must_match: opts
                .outputs
                .iter()
                .copied()
                .chain([Topic::CtlDone])
                .collect(),
        })
    }

    /// Run id of the session.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// Roles seen alive so far.
    pub fn alive(&self) -> &HashSet<Role> {
        &self.alive
    }

    fn next_event(&mut self, timeout: Duration) -> Result<Event, RecvTimeoutError> {
        self.rx.recv_timeout(timeout)
    }
}

impl Transport for ZenohTransport {
    fn wait_ready(&mut self, roles: &[Role], timeout: Duration) -> Result<(), BusError> {
        let deadline = Instant::now() + timeout;
        let timed_out = |role: Role, what: String| BusError::Timeout {
            role,
            what,
            secs: timeout.as_secs_f64(),
        };
        while !roles.iter().all(|r| self.alive.contains(r)) {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.next_event(left) {
                Ok(Event::Alive(r)) => {
                    self.alive.insert(r);
                }
                Ok(Event::Lost(r)) => {
                    self.alive.remove(&r);
                }
                Ok(Event::Msg(t, b)) => self.pending.push_back((t, b)),
                Err(RecvTimeoutError::Timeout) => {
                    let missing: Vec<&str> = roles
                        .iter()
                        .filter(|r| !self.alive.contains(r))
                        .map(|r| r.name())
                        .collect();
                    return Err(timed_out(
                        self.role,
                        format!("roles to come alive: {}", missing.join(", ")),
                    ));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(zerr(self.role, "session closed"))
                }
            }
        }
        // Publishers matched: wait on each publisher's matching listener (no polling sleeps).
        let mut topics = self.must_match.clone();
        topics.sort();
        for t in topics {
            let p = &self.publishers[&t];
            if p.matching_status()
                .wait()
                .map_err(|e| zerr(self.role, e))?
                .matching()
            {
                continue;
            }
            let listener = p
                .matching_listener()
                .wait()
                .map_err(|e| zerr(self.role, e))?;
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                match listener.recv_timeout(left) {
                    Ok(Some(s)) if s.matching() => break,
                    Ok(Some(_)) => continue,
                    Ok(None) => return Err(timed_out(self.role, format!("a subscriber of {t}"))),
                    Err(e) => return Err(zerr(self.role, e)),
                }
            }
        }
        Ok(())
    }

    fn publish(&mut self, topic: Topic, bytes: &[u8]) -> Result<(), BusError> {
        let p = self
            .publishers
            .get(&topic)
            .ok_or_else(|| zerr(self.role, format!("no publisher declared for {topic}")))?;
        p.put(bytes.to_vec()).wait().map_err(|e| zerr(self.role, e))
    }

    fn recv(&mut self, timeout: Duration) -> Result<(Topic, Vec<u8>), BusError> {
        if let Some(m) = self.pending.pop_front() {
            return Ok(m);
        }
        let deadline = Instant::now() + timeout;
        loop {
            let now = Instant::now();
            if !self.finished {
                if let Some((&peer, _)) = self
                    .lost_since
                    .iter()
                    .find(|(_, t)| now.duration_since(**t) >= LOSS_GRACE)
                {
                    return Err(BusError::PeerLost {
                        role: self.role,
                        peer,
                    });
                }
            }
            let next_grace = self.lost_since.values().map(|t| *t + LOSS_GRACE).min();
            let wake = next_grace.map_or(deadline, |g| g.min(deadline));
            match self.next_event(wake.saturating_duration_since(now)) {
                Ok(Event::Msg(t, b)) => return Ok((t, b)),
                Ok(Event::Alive(r)) => {
                    self.alive.insert(r);
                    self.lost_since.remove(&r);
                }
                Ok(Event::Lost(r)) => {
                    self.alive.remove(&r);
                    if r != Role::Supervisor {
                        self.lost_since.entry(r).or_insert_with(Instant::now);
                    }
                }
                Err(RecvTimeoutError::Timeout) if Instant::now() < deadline => continue,
                Err(RecvTimeoutError::Timeout) => {
                    return Err(BusError::Timeout {
                        role: self.role,
                        what: "the next message".into(),
                        secs: timeout.as_secs_f64(),
                    })
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(zerr(self.role, "session closed"))
                }
            }
        }
    }

    fn mark_finished(&mut self) {
        self.finished = true;
    }
}
