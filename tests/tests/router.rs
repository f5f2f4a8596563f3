//! Issue 15, more than one host: two runs at once, their roles in two network namespaces joined by a
//! veth pair (made and removed here, addresses inside those namespaces only), every session a client of
//! one `atp router` with access control (`--credentials`: each run authenticates as its run id and may
//! use only `atp/<run-id>/**`). The router and both recorders live in one namespace, the six solver
//! roles in the other; every role is launched by hand with `--router`. Both recordings are
//! complete (every envelope consecutive, nothing lost, duplicated or reordered) and `atp replay` finds
//! every role `identical`. Three intruders try run A while it runs: an md with no password and one with
//! run B's password are refused by the router's authentication; an md authenticated as run B (run B's
//! credentials, run A's keys) is refused by the access control — it never sees run A's roles and gives up
//! at its start barrier, and run A's recorder sees no message from it (an md it let in would duplicate
//! every `md_out` step: envelope anomalies).
//!
//! Needs root and `ip` (iproute2). Without them the test skips with a message; under `ATP_CI=1` it fails.

use atp_tests::{assert_replays_identical, atp_bin, recording, scene, workspace_root, TempDir};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Two namespaces and the processes started in them; all removed on drop.
struct Net {
    names: [String; 2],
    children: Vec<Child>,
}

impl Drop for Net {
    fn drop(&mut self) {
        for c in &mut self.children {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
    }
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

/// Namespaces `atp-r<pid>` (router side, 10.231.<k>.1) and `atp-h<pid>` (hosts, .2) with a veth pair.
fn make_net() -> Result<(Net, String), String> {
    let pid = std::process::id();
    let k = pid % 250 + 1;
    let net = Net {
        names: [format!("atp-r{pid}"), format!("atp-h{pid}")],
        children: vec![],
    };
    let (r, h) = (net.names[0].clone(), net.names[1].clone());
    let (vr, vh) = (
        format!("atr{}", pid % 100_000),
        format!("ath{}", pid % 100_000),
    );
    let (ar, ah) = (format!("10.231.{k}.1"), format!("10.231.{k}.2"));
    ip(&["netns", "add", &r])?;
    ip(&["netns", "add", &h])?;
    ip(&["link", "add", &vr, "type", "veth", "peer", "name", &vh])?;
    ip(&["link", "set", &vr, "netns", &r])?;
    ip(&["link", "set", &vh, "netns", &h])?;
    for (ns, dev, addr) in [(&r, &vr, &ar), (&h, &vh, &ah)] {
        ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
        ip(&["-n", ns, "link", "set", dev, "up"])?;
        ip(&["-n", ns, "link", "set", "lo", "up"])?;
    }
    Ok((net, ar))
}

/// `atp ARGS` inside namespace `ns` with environment `env`, output to `DIR/<log>.{out,err}`.
fn spawn(ns: &str, env: &[(&str, &str)], args: &[String], dir: &TempDir, log: &str) -> Child {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns])
        .arg(atp_bin())
        .args(args)
        .current_dir(workspace_root())
        .env_remove("ATP_RUN_PASSWORD")
        .env_remove("ATP_RUN_USER")
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join(&format!("{log}.out"))).unwrap())
        .stderr(std::fs::File::create(dir.join(&format!("{log}.err"))).unwrap());
    c.spawn()
        .unwrap_or_else(|e| panic!("cannot start {c:?}: {e}"))
}

fn wait(c: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            return s;
        }
        assert!(t0.elapsed() < limit, "a process ran past {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn err_of(dir: &TempDir, log: &str) -> String {
    std::fs::read_to_string(dir.join(&format!("{log}.err"))).unwrap_or_default()
}

#[test]
fn two_runs_through_a_router_with_access_control() {
    let (mut net, router_addr) = match make_net() {
        Ok(n) => n,
        Err(e) => {
            assert!(
                std::env::var("ATP_CI").as_deref() != Ok("1"),
                "ATP_CI=1 but network namespaces cannot be made (root and iproute2 needed): {e}"
            );
            eprintln!("skipped: network namespaces cannot be made here ({e})");
            return;
        }
    };
    let [router_ns, hosts_ns] = net.names.clone();
    let dir = TempDir::new("router");
    let pid = std::process::id();
    let runs = [format!("ra{pid}"), format!("rb{pid}")];
    let passwords = [format!("pa-{pid}-7f3"), format!("pb-{pid}-c21")];
    let creds = dir.join("credentials");
    std::fs::write(
        &creds,
        format!(
            "# run-id:password\n{}:{}\n{}:{}\n",
            runs[0], passwords[0], runs[1], passwords[1]
        ),
    )
    .unwrap();
    let ep = format!("tcp/{router_addr}:7447");
    let t0 = Instant::now();
    net.children.push(spawn(
        &router_ns,
        &[],
        &[
            "router".into(),
            "--listen".into(),
            ep.clone(),
            "--credentials".into(),
            creds.display().to_string(),
        ],
        &dir,
        "router",
    ));
    // The router is up once it says so.
    while !err_of(&dir, "router").contains("listening") {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the router did not start: {}",
            err_of(&dir, "router")
        );
        assert!(
            net.children[0].try_wait().unwrap().is_none(),
            "the router exited: {}",
            err_of(&dir, "router")
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let chain = scene("chain1d.toml").display().to_string();
    let steps = 1500u64;
    let sets = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec![
            "--set".into(),
            format!("time.steps={steps}"),
            "--set".into(),
            "bus.flush_every=50".into(),
        ];
        for e in extra {
            v.push("--set".into());
            v.push(e.to_string());
        }
        v
    };
    let role_args = |role: &str, run: &str, extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec![
            role.into(),
            "--run-id".into(),
            run.into(),
            "--router".into(),
            ep.clone(),
            chain.clone(),
        ];
        v.extend(sets(extra));
        v
    };
    // The intruders first, so that they are there for the whole of run A's start.
    let intruders = [
        ("no-password", vec![]),
        (
            "wrong-password",
            vec![("ATP_RUN_PASSWORD", passwords[1].as_str())],
        ),
        (
            "run-b-credentials",
            vec![
                ("ATP_RUN_USER", runs[1].as_str()),
                ("ATP_RUN_PASSWORD", passwords[1].as_str()),
            ],
        ),
    ];
    let first_intruder = net.children.len();
    for (name, env) in &intruders {
        net.children.push(spawn(
            &hosts_ns,
            env,
            &role_args("md", &runs[0], &["bus.timeout_s=8"]),
            &dir,
            name,
        ));
    }
    let first_role = net.children.len();
    for (run, pw) in runs.iter().zip(&passwords) {
        let env = [("ATP_RUN_PASSWORD", pw.as_str())];
        let mut rec = role_args("record", run, &[]);
        rec.extend([
            "--out".into(),
            dir.join(&format!("{run}.mcap")).display().to_string(),
        ]);
        net.children.push(spawn(
            &router_ns,
            &env,
            &rec,
            &dir,
            &format!("{run}-record"),
        ));
        for role in ["continuum", "md", "bridge"] {
            net.children.push(spawn(
                &hosts_ns,
                &env,
                &role_args(role, run, &[]),
                &dir,
                &format!("{run}-{role}"),
            ));
        }
    }
    // Both runs finish, every role with exit 0.
    let names: Vec<String> = runs
        .iter()
        .flat_map(|r| ["record", "continuum", "md", "bridge"].map(|x| format!("{r}-{x}")))
        .collect();
    for (i, name) in names.iter().enumerate() {
        let st = wait(&mut net.children[first_role + i], Duration::from_secs(120));
        assert!(st.success(), "{name} failed ({st}): {}", err_of(&dir, name));
    }
    let both = t0.elapsed();
    // The intruders are refused: each exits non-zero with one line.
    for (i, (name, _)) in intruders.iter().enumerate() {
        let st = wait(
            &mut net.children[first_intruder + i],
            Duration::from_secs(60),
        );
        let err = err_of(&dir, name);
        eprintln!("intruder {name}: {st}, {:?}", err.trim());
        assert!(!st.success(), "intruder {name} was not refused: {err}");
        assert_eq!(err.trim().lines().count(), 1, "intruder {name}: {err}");
        if *name == "run-b-credentials" {
            // Authenticated, but the access control hides run A from it: it never sees a role of run A.
            assert!(
                err.contains("roles to come alive") && err.contains("continuum"),
                "intruder {name}: {err}"
            );
        } else {
            assert!(
                err.contains("cannot open a session through the router"),
                "intruder {name}: {err}"
            );
        }
    }
    // Both recordings complete, their envelopes consecutive (an intruding md would duplicate md_out),
    // every role replays identical.
    for run in &runs {
        let path = dir.join(&format!("{run}.mcap"));
        let rec = recording(&path);
        assert_eq!(rec.run_id(), Some(run.as_str()));
        assert!(rec.truncated.is_none(), "{run}: {:?}", rec.truncated);
        let env = &rec.envelopes;
        assert_eq!(
            env.get("anomalies").map(String::as_str),
            Some("0"),
            "{run}: {env:?}"
        );
        assert_eq!(
            env.get("count/md_out").map(String::as_str),
            Some(steps.to_string().as_str()),
            "{run}: {env:?}"
        );
        assert_replays_identical(&path, &["continuum", "md", "bridge"]);
    }
    eprintln!(
        "two runs of {steps} steps through the router across two namespaces: {:.1} s; intruders refused",
        both.as_secs_f64()
    );
}
