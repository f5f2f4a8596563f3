//! The participant loop over the in-memory and Zenoh transports with two toy participants: a ping-pong
//! of N rounds, the end-of-run acknowledgement through the recorder role, and the loss of a peer.

use bus::memory::MemoryBus;
use bus::zenoh_transport::{ZenohOptions, ZenohTransport};
use bus::{
    run_participant, BusError, LoopConfig, Outgoing, Participant, ParticipantError, Transport,
};
use schemas::{decode, encode, Done, Envelope, Finish, Role, Topic};
use std::time::Duration;

const ROUNDS: u64 = 50;

/// Continuum role: sends coarse(n), waits correction(n), n < ROUNDS. Bridge role: answers each coarse.
struct Toy {
    role: Role,
    run: String,
    n: u64,
    seen: Vec<u64>,
    fail_at: Option<u64>,
}

impl Toy {
    fn out(&self, topic: Topic, step: u64) -> Outgoing {
        let env = Envelope::new(topic, &self.run, self.role, step, step as f64);
        Outgoing {
            topic,
            bytes: encode(topic, &env, &vec![step as f64; 3]).unwrap(),
        }
    }
}

impl Participant for Toy {
    fn role(&self) -> Role {
        self.role
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(vec![if self.role == Role::Continuum {
            Topic::Correction
        } else {
            Topic::Coarse
        }])
    }
    fn outputs(&self) -> Vec<Topic> {
        vec![if self.role == Role::Continuum {
            Topic::Coarse
        } else {
            Topic::Correction
        }]
    }
    fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError> {
        Ok(if self.role == Role::Continuum {
            vec![self.out(Topic::Coarse, 0)]
        } else {
            vec![]
        })
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> Result<Vec<Outgoing>, ParticipantError> {
        let (env, body): (Envelope, Vec<f64>) = decode(topic, &self.run, bytes)?;
        assert_eq!(body, vec![env.step as f64; 3]);
        self.seen.push(env.step);
        if Some(env.step) == self.fail_at {
            return Err("toy failure".into());
        }
        self.n = env.step + 1;
        Ok(match self.role {
            Role::Continuum if self.n < ROUNDS => vec![self.out(Topic::Coarse, self.n)],
            Role::Continuum => vec![],
            _ => vec![self.out(Topic::Correction, env.step)],
        })
    }
    fn finished(&self) -> bool {
        self.n >= ROUNDS
    }
    fn steps_done(&self) -> u64 {
        self.n
    }
}

/// Minimal recorder role: finishes the run when both toys are done.
struct Closer {
    run: String,
    done: Vec<Role>,
    finished: bool,
}

impl Participant for Closer {
    fn role(&self) -> Role {
        Role::Record
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(vec![Topic::CtlDone])
    }
    fn outputs(&self) -> Vec<Topic> {
        vec![Topic::CtlFinish]
    }
    fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError> {
        Ok(vec![])
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> Result<Vec<Outgoing>, ParticipantError> {
        if topic != Topic::CtlDone {
            return Ok(vec![]);
        }
        let (env, _): (Envelope, Done) = decode(topic, &self.run, bytes)?;
        self.done.push(env.sender);
        if self.done.len() < 2 {
            return Ok(vec![]);
        }
        self.finished = true;
        let env = Envelope::new(Topic::CtlFinish, &self.run, Role::Record, 0, 0.0);
        Ok(vec![Outgoing {
            topic: Topic::CtlFinish,
            bytes: encode(Topic::CtlFinish, &env, &Finish {})?,
        }])
    }
    fn finished(&self) -> bool {
        self.finished
    }
    fn steps_done(&self) -> u64 {
        0
    }
}

fn toys(run: &str, fail_at: Option<u64>) -> Vec<Box<dyn Participant + Send>> {
    vec![
        Box::new(Toy {
            role: Role::Continuum,
            run: run.into(),
            n: 0,
            seen: vec![],
            fail_at: None,
        }),
        Box::new(Toy {
            role: Role::Bridge,
            run: run.into(),
            n: 0,
            seen: vec![],
            fail_at,
        }),
        Box::new(Closer {
            run: run.into(),
            done: vec![],
            finished: false,
        }),
    ]
}

fn config(run: &str) -> LoopConfig {
    LoopConfig {
        run_id: run.into(),
        roles: vec![Role::Continuum, Role::Bridge, Role::Record],
        timeout: Duration::from_secs(20),
        stop: None,
    }
}

fn run_all(
    parts: Vec<Box<dyn Participant + Send>>,
    transports: Vec<Box<dyn Transport + Send>>,
    run: &str,
) -> Vec<Result<u64, BusError>> {
    std::thread::scope(|s| {
        let hs: Vec<_> = parts
            .into_iter()
            .zip(transports)
            .map(|(mut p, mut t)| {
                let cfg = config(run);
                s.spawn(move || run_participant(p.as_mut(), t.as_mut(), &cfg).map(|st| st.handled))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

#[test]
fn memory_ping_pong_runs_to_the_end_with_acknowledgement() {
    let bus = MemoryBus::new();
    let parts = toys("m1", None);
    let ts: Vec<Box<dyn Transport + Send>> = parts
        .iter()
        .map(|p| Box::new(bus.endpoint(p.role(), p.inputs())) as _)
        .collect();
    let r = run_all(parts, ts, "m1");
    assert_eq!(
        r.iter().map(|x| *x.as_ref().unwrap()).collect::<Vec<_>>(),
        vec![ROUNDS, ROUNDS, 2]
    );
}

#[test]
fn memory_a_failing_participant_is_reported_as_lost_to_the_others() {
    let bus = MemoryBus::new();
    let parts = toys("m2", Some(7));
    let ts: Vec<Box<dyn Transport + Send>> = parts
        .iter()
        .map(|p| Box::new(bus.endpoint(p.role(), p.inputs())) as _)
        .collect();
    let r = run_all(parts, ts, "m2");
    assert_bridge_failed_and_lost(&r, &[0, 2]);
}

/// The bridge toy failed in its own code, and the participants at `lost_by` saw it as a lost peer.
fn assert_bridge_failed_and_lost(r: &[Result<u64, BusError>], lost_by: &[usize]) {
    assert!(
        matches!(
            &r[1],
            Err(BusError::Participant {
                role: Role::Bridge,
                ..
            })
        ),
        "{:?}",
        r[1]
    );
    for &i in lost_by {
        assert!(
            matches!(
                &r[i],
                Err(BusError::PeerLost {
                    peer: Role::Bridge,
                    ..
                })
            ),
            "{:?}",
            r[i]
        );
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn zenoh_transports(
    run: &str,
    parts: &[Box<dyn Participant + Send>],
) -> Vec<Box<dyn Transport + Send>> {
    let open = |p: &Box<dyn Participant + Send>, ep: &str| {
        let rec = p.role() == Role::Record;
        ZenohTransport::open(&ZenohOptions {
            run_id: run.into(),
            role: p.role(),
            listen: vec![if rec {
                ep.to_string()
            } else {
                "tcp/127.0.0.1:0".into()
            }],
            connect: if rec { vec![] } else { vec![ep.to_string()] },
            inputs: p.inputs(),
            outputs: p.outputs(),
            declare_token: true,
            lease: None,
            via_router: false,
            credentials: None,
        })
    };
    // The recorder listens first, on a port just found free; another test of this binary may take that
    // port between `free_port` and the bind (its peers listen on ephemeral ports), so a port in use is
    // tried again with a new one.
    let rec_at = parts
        .iter()
        .position(|p| p.role() == Role::Record)
        .expect("a recorder");
    let (ep, rec_t) = (0..20)
        .find_map(|_| {
            let ep = format!("tcp/127.0.0.1:{}", free_port());
            match open(&parts[rec_at], &ep) {
                Ok(t) => Some((ep, t)),
                Err(e) if e.to_string().contains("Address already in use") => None,
                Err(e) => panic!("the recorder's transport: {e}"),
            }
        })
        .expect("a free port for the recorder within 20 tries");
    let mut rec_t = Some(rec_t);
    parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let t = if i == rec_at {
                rec_t.take().expect("the recorder's transport")
            } else {
                open(p, &ep).unwrap()
            };
            Box::new(t) as Box<dyn Transport + Send>
        })
        .collect()
}

#[test]
fn zenoh_ping_pong_runs_to_the_end_with_acknowledgement() {
    let parts = toys("z1", None);
    let ts = zenoh_transports("z1", &parts);
    let r = run_all(parts, ts, "z1");
    assert_eq!(
        r.iter().map(|x| *x.as_ref().unwrap()).collect::<Vec<_>>(),
        vec![ROUNDS, ROUNDS, 2]
    );
}

#[test]
fn zenoh_losing_a_peer_aborts_the_others_naming_it() {
    let parts = toys("z2", Some(7));
    let ts = zenoh_transports("z2", &parts);
    let r = run_all(parts, ts, "z2");
    assert_bridge_failed_and_lost(&r, &[0]);
}
