//! The MCAP recorder (DESIGN §7) and the reader used by replay and by `summary.json`.
//!
//! File layout: zstd-compressed chunks, one channel per topic with message encoding `bincode` and the
//! schema name/version in the channel metadata; `diag/<role>` also on a JSON channel (`<topic>.json`,
//! jsonschema) for Foxglove; the scene as the attachment `scene.toml`; run id and versions as the metadata
//! record `atp`. The current chunk is closed and flushed to disk every `flush_every` steps of the clock
//! topic, so a crash loses at most those steps and leaves every flushed chunk readable by a streaming
//! reader. The recorder also closes the run: once every expected role has sent `ctl/done` it finishes the
//! file and publishes `ctl/finish`.

use crate::participant::{Outgoing, Participant, ParticipantError};
use schemas::{decode, encode, peek_envelope, Diag, Envelope, Finish, Role, Topic, SCHEMA_VERSION};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// What to record.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Output file.
    pub path: PathBuf,
    /// Run id.
    pub run_id: String,
    /// Roles whose `ctl/done` ends the run.
    pub roles: Vec<Role>,
    /// Scene text, stored as an attachment.
    pub scene: String,
    /// Topic whose envelope step drives flushing.
    pub clock: Topic,
    /// Close and flush the chunk every this many steps of the clock topic (≥ 1).
    pub flush_every: u64,
    /// Extra metadata (versions, scene hash, …).
    pub metadata: BTreeMap<String, String>,
    /// Foxglove visual channels every this many particle steps (`viz/atoms`, `viz/particles`,
    /// [`crate::viz`]); 0 = none.
    pub viz_every: u64,
    /// Boltzmann's constant over the units' kinetic-energy factor (m|v|²/(d·kb) is a temperature): the
    /// visual channels colour the atoms by their kinetic temperature; 0 = by their displacement.
    pub kb: f64,
}

/// Uncompressed bytes after which a chunk is closed even before `flush_every` steps. Chunks are normally
/// closed by `flush_every`; this bounds the per-chunk message index (16 bytes a message) when a scene sets
/// a large `flush_every`. The MCAP writer keeps one chunk index per chunk in memory until the summary
/// is written (≈ 0.3 kB of heap with the recorder's 10–15 channels, bus/examples/recorder_rss.rs),
/// so the number of chunks — one per `flush_every` steps here — is what a long run's recorder memory grows
/// by: 10⁶ soak rounds with `flush_every` = 1000 are 1000 chunks, ≈ 0.3 MB.
pub const CHUNK_LIMIT: u64 = 4 << 20;

/// The recorder as a bus participant.
pub struct Recorder {
    cfg: RecorderConfig,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<Topic, u16>,
    json_channels: HashMap<Role, u16>,
    sequence: u32,
    done: HashSet<Role>,
    last_step: u64,
    envelopes: EnvelopeCheck,
    viz: crate::viz::Viz,
    viz_channels: HashMap<&'static str, u16>,
}

/// The recorder's check of the lock-step envelopes: on every data topic each message's step must be the
/// previous one's plus one (the first may be any step), so a lost, duplicated or reordered message shows
/// as an anomaly. Written at the end of the recording as the MCAP metadata record `atp.envelopes`.
#[derive(Debug, Clone, Default)]
pub struct EnvelopeCheck {
    /// Per data topic: messages seen and the last step.
    per_topic: BTreeMap<String, (u64, u64)>,
    /// Messages checked (data topics).
    pub checked: u64,
    /// Anomalies found.
    pub anomalies: u64,
    /// The first few anomalies, one line each.
    pub first: Vec<String>,
}

impl EnvelopeCheck {
    /// Checks one data message of `topic` at `step`.
    pub fn check(&mut self, topic: Topic, step: u64) {
        self.checked += 1;
        let e = self.per_topic.entry(topic.path()).or_insert((0, u64::MAX));
        let expected = e.1.wrapping_add(1);
        if e.0 > 0 && step != expected {
            self.anomalies += 1;
            if self.first.len() < 10 {
                let what = if step < expected {
                    "duplicated or reordered"
                } else {
                    "lost before it"
                };
                self.first.push(format!(
                    "{}: step {step} after step {} ({what})",
                    topic.path(),
                    e.1
                ));
            }
        }
        e.0 += 1;
        e.1 = step;
    }

    /// The metadata record's entries: `checked`, `anomalies`, `count/<topic>`, `last/<topic>`,
    /// `first_anomalies`.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("checked".into(), self.checked.to_string());
        m.insert("anomalies".into(), self.anomalies.to_string());
        for (t, (n, last)) in &self.per_topic {
            m.insert(format!("count/{t}"), n.to_string());
            m.insert(format!("last/{t}"), last.to_string());
        }
        m.insert("first_anomalies".into(), self.first.join("; "));
        m
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

const DIAG_JSON_SCHEMA: &str = r#"{"type":"object","properties":{"role":{"type":"string"},"step":{"type":"integer"},"compute_s":{"type":"number"},"wait_s":{"type":"number"}}}"#;

impl Recorder {
    /// Creates the file and writes the header, metadata and scene attachment.
    pub fn create(cfg: RecorderConfig) -> Result<Recorder, ParticipantError> {
        let file = File::create(&cfg.path)
            .map_err(|e| format!("cannot create {}: {e}", cfg.path.display()))?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // One zstd context on the recorder's thread: mcap's default (one worker per physical
            // core) makes a new multithreaded context of ≈ 40 MB per chunk, mapped afresh each time, so
            // the resident memory swung by up to 1.4 MB with where in its chunk a sample fell and the
            // workers' malloc arenas grew; single-threaded, the context is reused from the heap and the
            // recorder's memory is flat (bus/examples/recorder_rss.rs, atp bench soak).
            .compression_threads(0)
            .chunk_size(Some(CHUNK_LIMIT))
            .profile("atp")
            .library(format!("atp {}", env!("CARGO_PKG_VERSION")));
        let mut writer = opts.create(BufWriter::new(file))?;
        let mut meta = cfg.metadata.clone();
        meta.insert("run_id".into(), cfg.run_id.clone());
        meta.insert("schema_version".into(), SCHEMA_VERSION.to_string());
        meta.insert("atp_version".into(), env!("CARGO_PKG_VERSION").into());
        meta.insert(
            "roles".into(),
            cfg.roles
                .iter()
                .map(|r| r.name())
                .collect::<Vec<_>>()
                .join(","),
        );
        writer.write_metadata(&mcap::records::Metadata {
            name: "atp".into(),
            metadata: meta,
        })?;
        let t = now_ns();
        writer.attach(&mcap::Attachment {
            log_time: t,
            create_time: t,
            name: "scene.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(cfg.scene.as_bytes()),
        })?;
        let mut channels = HashMap::new();
        let mut topics: Vec<Topic> = Topic::DATA.to_vec();
        topics.extend([Topic::CtlDone, Topic::CtlFinish]);
        topics.extend(cfg.roles.iter().map(|r| Topic::Diag(*r)));
        topics.extend(
            cfg.roles
                .iter()
                .filter(|r| Topic::SNAPSHOT_ROLES.contains(r))
                .map(|r| Topic::Snapshot(*r)),
        );
        for t in topics {
            let sid = writer.add_schema(t.schema_name(), "bincode", &[])?;
            let mut m = BTreeMap::new();
            m.insert("schema".into(), t.schema_name().to_string());
            m.insert("schema_version".into(), SCHEMA_VERSION.to_string());
            m.insert(
                "codec".into(),
                "bincode 2.0.1 serde, standard config (varint, little endian)".into(),
            );
            channels.insert(t, writer.add_channel(sid, &t.path(), "bincode", &m)?);
        }
        let jsid = writer.add_schema("atp.Diag", "jsonschema", DIAG_JSON_SCHEMA.as_bytes())?;
        let mut json_channels = HashMap::new();
        for r in &cfg.roles {
            let id = writer.add_channel(
                jsid,
                &format!("{}.json", Topic::Diag(*r).path()),
                "json",
                &BTreeMap::new(),
            )?;
            json_channels.insert(*r, id);
        }
        let mut viz_channels = HashMap::new();
        if cfg.viz_every > 0 {
            let vsid = writer.add_schema(
                "foxglove.SceneUpdate",
                "jsonschema",
                crate::viz::SCENE_UPDATE_SCHEMA.as_bytes(),
            )?;
            for t in crate::viz::VIZ_TOPICS {
                viz_channels.insert(t, writer.add_channel(vsid, t, "json", &BTreeMap::new())?);
            }
        }
        writer.flush()?;
        let viz = crate::viz::Viz::new(cfg.viz_every, cfg.kb);
        Ok(Recorder {
            viz,
            viz_channels,
            cfg,
            writer: Some(writer),
            channels,
            json_channels,
            sequence: 0,
            done: HashSet::new(),
            last_step: 0,
            envelopes: EnvelopeCheck::default(),
        })
    }

    fn write(&mut self, channel: u16, bytes: &[u8]) -> Result<(), ParticipantError> {
        let w = self.writer.as_mut().ok_or("recording already finished")?;
        let t = now_ns();
        self.sequence += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time: t,
                publish_time: t,
            },
            bytes,
        )?;
        Ok(())
    }

    /// Writes the messages of an interrupted run's recording before the live ones (resume, see
    /// [`crate::resume`]) and flushes them to disk, so the resumed file holds the whole run.
    pub fn prefill(&mut self, messages: &[RecordedMessage]) -> Result<(), ParticipantError> {
        for m in messages {
            self.handle(m.topic, &m.bytes)?;
        }
        self.writer
            .as_mut()
            .ok_or("recording already finished")?
            .flush()?;
        Ok(())
    }

    /// Finishes the file (summary, footer). Called at the end of a run and when the run is aborted, so
    /// an aborted run's recording is complete up to the abort.
    pub fn finish(&mut self) -> Result<(), ParticipantError> {
        if let Some(mut w) = self.writer.take() {
            w.write_metadata(&mcap::records::Metadata {
                name: "atp.envelopes".into(),
                metadata: self.envelopes.metadata(),
            })?;
            w.finish()?;
            if self.envelopes.anomalies > 0 {
                eprintln!(
                    "atp record: {} envelope anomalies in {} data messages: {}",
                    self.envelopes.anomalies,
                    self.envelopes.checked,
                    self.envelopes.first.join("; ")
                );
            }
        }
        Ok(())
    }

    /// The envelope check so far.
    pub fn envelopes(&self) -> &EnvelopeCheck {
        &self.envelopes
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

impl Participant for Recorder {
    fn role(&self) -> Role {
        Role::Record
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        None
    }
    fn outputs(&self) -> Vec<Topic> {
        vec![Topic::CtlFinish]
    }
    fn start(&mut self) -> Result<Vec<Outgoing>, ParticipantError> {
        Ok(vec![])
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> Result<Vec<Outgoing>, ParticipantError> {
        if topic == Topic::CtlFinish {
            return Ok(vec![]);
        }
        let Some(&ch) = self.channels.get(&topic) else {
            return Ok(vec![]); // diag of a role that is not part of this run: not ours to record
        };
        self.write(ch, bytes)?;
        for (t, json) in self.viz.on(&self.cfg.run_id, topic, bytes)? {
            if let Some(&vc) = self.viz_channels.get(t) {
                self.write(vc, json.as_bytes())?;
            }
        }
        let env = peek_envelope(topic, bytes)?;
        if Topic::DATA.contains(&topic) {
            self.envelopes.check(topic, env.step);
        }
        if let Topic::Diag(r) = topic {
            let (_, d): (Envelope, Diag) = decode(topic, &self.cfg.run_id, bytes)?;
            let json = format!(
                r#"{{"role":"{}","step":{},"compute_s":{},"wait_s":{}}}"#,
                r.name(),
                d.step,
                d.compute_s,
                d.wait_s
            );
            if let Some(&jc) = self.json_channels.get(&r) {
                self.write(jc, json.as_bytes())?;
            }
        }
        if topic == self.cfg.clock && env.step >= self.last_step + self.cfg.flush_every.max(1) {
            self.last_step = env.step;
            self.writer
                .as_mut()
                .ok_or("recording already finished")?
                .flush()?;
        }
        if topic == Topic::CtlDone {
            self.done.insert(env.sender);
            if self.cfg.roles.iter().all(|r| self.done.contains(r)) {
                self.finish()?;
                let env = Envelope::new(
                    Topic::CtlFinish,
                    &self.cfg.run_id,
                    Role::Record,
                    env.step,
                    0.0,
                );
                return Ok(vec![Outgoing {
                    topic: Topic::CtlFinish,
                    bytes: encode(Topic::CtlFinish, &env, &Finish {})?,
                }]);
            }
        }
        Ok(vec![])
    }
    fn finished(&self) -> bool {
        self.writer.is_none()
    }
    fn steps_done(&self) -> u64 {
        self.last_step
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// Topic (the MCAP channel).
    pub topic: Topic,
    /// Encoded envelope + body, as it crossed the bus.
    pub bytes: Vec<u8>,
}

/// A recording read back.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Messages on bincode channels, in file order.
    pub messages: Vec<RecordedMessage>,
    /// Attachments by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// The `atp` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// The recorder's envelope check (`atp.envelopes`, [`EnvelopeCheck::metadata`]); empty in recordings
    /// made before it existed or cut before their end.
    pub envelopes: BTreeMap<String, String>,
    /// Why the file ends early (a recorder killed mid-write), if it does; the messages before the cut
    /// are all there.
    pub truncated: Option<String>,
}

impl Recording {
    /// The scene attachment as text.
    pub fn scene(&self) -> Option<String> {
        self.attachments
            .get("scene.toml")
            .map(|b| String::from_utf8_lossy(b).into_owned())
    }
    /// Run id from the metadata.
    pub fn run_id(&self) -> Option<&str> {
        self.metadata.get("run_id").map(|s| s.as_str())
    }
}

/// Largest record (or decompressed chunk) the reader accepts, bytes: the reader reserves a record's
/// claimed length before reading it, so a damaged or hostile length must not reach the allocator.
const RECORD_LIMIT: usize = 1 << 30;

/// A chunk's records, uncompressed: at most [`RECORD_LIMIT`] bytes, decompressed in one bounded call,
/// of exactly the size the header gives and with its CRC (when the header has one).
fn chunk_content(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    let size = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|&n| n <= RECORD_LIMIT)
        .ok_or_else(|| {
            format!(
                "a chunk claims {} uncompressed bytes",
                header.uncompressed_size
            )
        })?;
    let raw = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size)
            .map_err(|e| format!("a chunk does not decompress: {e}"))?,
        other => {
            return Err(format!(
                "chunk compression `{other}` is not read here (the recorder writes zstd)"
            ))
        }
    };
    if raw.len() != size {
        return Err(format!(
            "a chunk decompresses to {} bytes, its header says {size}",
            raw.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&raw);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC failed (expected {:08X}, got {crc:08X})",
                header.uncompressed_crc
            ));
        }
    }
    Ok(raw)
}

/// Reads a recording written by [`Recorder`]. Error: one line naming the file and what is wrong.
pub fn read_recording(path: &Path) -> Result<Recording, String> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let buf = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad =
        |e: mcap::McapError| format!("{}: not a readable MCAP recording: {e}", path.display());
    let mut rec = Recording::default();
    let mut channel_topic: HashMap<u16, Option<Topic>> = HashMap::new();
    // The sans-IO reader with a record-length limit, chunks emitted whole; each chunk is then
    // decompressed here in one bounded call and checked against its CRC before any of its records is
    // read. Found by tests/tests/fuzz.rs: `mcap`'s own chunk reading checks the CRC only after the
    // records (a damaged record length aborted the process on its allocation) and its zstd loop can
    // spin forever on a damaged frame (tests/fixtures/fuzz/).
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(RECORD_LIMIT)
            .with_emit_chunks(true)
            .with_validate_chunk_crcs(false),
    );
    let mut fed = 0usize;
    let mut records = 0usize;
    loop {
        match reader.next_event() {
            None => break,
            Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                if fed == buf.len() {
                    // A recorder that was killed leaves a tail cut inside a record (or a chunk): keep
                    // what precedes it.
                    if records == 0 {
                        return Err(bad(mcap::McapError::UnexpectedEof));
                    }
                    rec.truncated = Some("the file ends inside a record".into());
                    break;
                }
                let n = n.clamp(1, buf.len() - fed);
                reader.insert(n).copy_from_slice(&buf[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                records += 1;
                match mcap::parse_record(opcode, data).map_err(bad)? {
                    mcap::records::Record::Chunk { header, data } => {
                        let raw = chunk_content(&header, &data).map_err(|e| {
                            format!("{}: not a readable MCAP recording: {e}", path.display())
                        })?;
                        let mut at = 0usize;
                        while at < raw.len() {
                            let (op, body) = raw
                                .get(at..at + 9)
                                .and_then(|h| {
                                    let len = u64::from_le_bytes(h[1..9].try_into().ok()?);
                                    let end = (at + 9).checked_add(usize::try_from(len).ok()?)?;
                                    Some((h[0], raw.get(at + 9..end)?))
                                })
                                .ok_or_else(|| {
                                    format!(
                                        "{}: not a readable MCAP recording: a record inside a chunk runs past its end",
                                        path.display()
                                    )
                                })?;
                            handle_record(
                                mcap::parse_record(op, body).map_err(bad)?,
                                &mut rec,
                                &mut channel_topic,
                            );
                            at += 9 + body.len();
                        }
                    }
                    other => handle_record(other, &mut rec, &mut channel_topic),
                }
            }
            Some(Err(e)) => return Err(bad(e)),
        }
    }
    Ok(rec)
}

fn handle_record(
    r: mcap::records::Record<'_>,
    rec: &mut Recording,
    channels: &mut HashMap<u16, Option<Topic>>,
) {
    use mcap::records::Record;
    match r {
        Record::Channel(c) => {
            let t = if c.message_encoding == "bincode" {
                Topic::from_path(&c.topic)
            } else {
                None
            };
            channels.insert(c.id, t);
        }
        Record::Message { header, data } => {
            if let Some(Some(t)) = channels.get(&header.channel_id) {
                rec.messages.push(RecordedMessage {
                    topic: *t,
                    bytes: data.into_owned(),
                });
            }
        }
        Record::Attachment { header, data, .. } => {
            rec.attachments.insert(header.name, data.into_owned());
        }
        Record::Metadata(m) if m.name == "atp" => rec.metadata = m.metadata,
        Record::Metadata(m) if m.name == "atp.envelopes" => rec.envelopes = m.metadata,
        _ => {}
    }
}
