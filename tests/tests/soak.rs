//! The soak's CI version: `atp bench soak 10000` — ten thousand lock-step rounds of a tiny 1D scene
//! through the supervisor and the four Zenoh processes, with the recorder's envelope check (nothing lost,
//! duplicated or reordered), flat memory per role, and the recording read back by the Python MCAP reader.
//! The million-round run is `atp bench soak` (README, "Reliability").

use atp_tests::atp;

#[test]
fn ten_thousand_rounds_lose_nothing_and_memory_stays_flat() {
    if std::process::Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .map(|o| !o.status.success())
        .unwrap_or(true)
    {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "ATP_CI=1 but `python3 -c 'import mcap'` fails: `pip install mcap`"
        );
        eprintln!("skipping the soak: no Python `mcap` (pip install mcap)");
        return;
    }
    let o = atp(["bench", "soak", "10000"]);
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "soak failed:\n{out}");
    assert!(out.contains("anomalies: 0"), "{out}");
    assert!(out.contains("soak: all checks passed"), "{out}");
}
