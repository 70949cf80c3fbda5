//! `run.mcap`'s writer: the MCAP records ([mcap.dev/spec](https://mcap.dev/spec)) of the log,
//! each chunk built whole in one reused buffer and handed to the file in one write.
//!
//! It writes what the `mcap` crate's writer writes with this log's options (uncompressed
//! chunks of 1 MiB, a message index per channel after each chunk, the summary with the
//! schemas, channels, statistics and chunk indexes, the summary offsets and every CRC), byte
//! for byte (a test checks it), without that writer's layers: there each message's record
//! went field by field through four writers, two CRCs and a buffer before the file's.
use std::io::Write;

use crc32fast::Hasher;

use super::Topic;

/// A sink the MCAP writer takes: a file, or memory in the benches and tests.
pub trait Sink: Write + Send {}
impl<T: Write + Send> Sink for T {}

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The opcodes of the records the log writes.
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0B;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// A chunk is closed before the message that would go into it once its records pass this
/// many bytes (the `mcap` crate's default).
pub const CHUNK_SIZE: usize = 1 << 20;

/// The record of a message before its data: opcode, length, channel, sequence, two times.
const MESSAGE_HEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// The log's encodings: every channel and schema is protobuf.
const ENCODING: &str = "protobuf";

fn mcap_string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Appends the record `op` whose content `content` writes.
fn record(out: &mut Vec<u8>, op: u8, content: impl FnOnce(&mut Vec<u8>)) {
    out.push(op);
    let at = out.len();
    out.extend_from_slice(&[0; 8]);
    content(out);
    let len = (out.len() - at - 8) as u64;
    out[at..at + 8].copy_from_slice(&len.to_le_bytes());
}

/// A map of channel ids to numbers: its length in bytes, then each entry.
fn int_map(out: &mut Vec<u8>, entries: impl ExactSizeIterator<Item = (u16, u64)>) {
    out.extend_from_slice(&((entries.len() * 10) as u32).to_le_bytes());
    for (k, v) in entries {
        out.extend_from_slice(&k.to_le_bytes());
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// One channel's schema and topic.
struct Channel {
    id: u16,
    schema_id: u16,
    topic: &'static str,
    /// Messages written on it (all chunks), and each of the open chunk's (log time, offset).
    count: u64,
    index: Vec<(u64, u64)>,
}

struct ChunkIndex {
    start_time: u64,
    end_time: u64,
    offset: u64,
    length: u64,
    message_index_offsets: Vec<(u16, u64)>,
    message_index_length: u64,
    size: u64,
}

/// `run.mcap` being written.
pub struct McapLog {
    sink: Box<dyn Sink>,
    /// Bytes handed to the sink so far.
    written: u64,
    /// The CRC of the data section so far.
    data_crc: Hasher,
    schemas: Vec<(u16, &'static str)>,
    schema_data: Vec<u8>,
    /// By id: the channel of id k is `channels[k - 1]`.
    channels: Vec<Channel>,
    /// The open chunk's records and the log times of its messages; the chunk is open when it
    /// holds a record.
    chunk: Vec<u8>,
    chunk_times: Option<(u64, u64)>,
    chunk_indexes: Vec<ChunkIndex>,
    times: Option<(u64, u64)>,
    seq: u32,
    last_time: u64,
    /// The records before and after a chunk's, built here and reused.
    scratch: Vec<u8>,
    /// The summary and footer are written (else a drop writes them).
    closed: bool,
}

impl McapLog {
    /// Starts a log with `topics` in `sink`.
    pub fn new(sink: Box<dyn Sink>, topics: &[Topic]) -> std::io::Result<McapLog> {
        let mut log = McapLog {
            sink,
            written: 0,
            data_crc: Hasher::new(),
            schemas: Vec::new(),
            schema_data: super::schema::schema_data(),
            channels: Vec::new(),
            chunk: Vec::with_capacity(CHUNK_SIZE + (64 << 10)),
            chunk_times: None,
            chunk_indexes: Vec::new(),
            times: None,
            seq: 0,
            last_time: 0,
            scratch: Vec::new(),
            closed: false,
        };
        let mut head = Vec::from(&MAGIC[..]);
        record(&mut head, op::HEADER, |o| {
            mcap_string(o, "");
            mcap_string(o, &format!("ttfs {}", env!("CARGO_PKG_VERSION")));
        });
        log.put(&head, true)?;
        for &t in topics {
            // One schema record per message (the three state channels share one); the
            // schemas and channels open the first chunk.
            let name = t.schema_name();
            let schema_id = match log.schemas.iter().find(|s| s.1 == name) {
                Some(s) => s.0,
                None => {
                    let id = log.schemas.len() as u16 + 1;
                    log.schemas.push((id, name));
                    schema_record(&mut log.chunk, id, name, &log.schema_data);
                    id
                }
            };
            let id = t.id();
            channel_record(&mut log.chunk, id, schema_id, t.name());
            if log.channels.len() < id as usize {
                log.channels.resize_with(id as usize, || Channel {
                    id: 0,
                    schema_id: 0,
                    topic: "",
                    count: 0,
                    index: Vec::new(),
                });
            }
            log.channels[id as usize - 1] = Channel {
                id,
                schema_id,
                topic: t.name(),
                count: 0,
                index: Vec::new(),
            };
        }
        Ok(log)
    }

    /// Creates `path` and starts a log in it.
    pub fn create(path: &std::path::Path, topics: &[Topic]) -> std::io::Result<McapLog> {
        let f = std::fs::File::create(path).map_err(|e| {
            std::io::Error::new(e.kind(), format!("cannot create {}: {e}", path.display()))
        })?;
        McapLog::new(Box::new(f), topics)
    }

    /// Hands `bytes` to the file (`data`: in the data section, under its CRC).
    fn put(&mut self, bytes: &[u8], data: bool) -> std::io::Result<()> {
        if data {
            self.data_crc.update(bytes);
        }
        self.sink
            .write_all(bytes)
            .map_err(|e| std::io::Error::new(e.kind(), format!("writing the MCAP log: {e}")))?;
        self.written += bytes.len() as u64;
        Ok(())
    }

    /// Writes one message on `topic` (one of the log's topics) at `log_time`.
    pub fn write(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> std::io::Result<()> {
        let id = topic.id();
        if self
            .channels
            .get(id as usize - 1)
            .is_none_or(|c| c.id != id)
        {
            return Err(std::io::Error::other(format!(
                "writing the MCAP log: the channel {} was not among the log's channels",
                topic.name()
            )));
        }
        if self.chunk.len() > CHUNK_SIZE {
            self.finish_chunk()?;
        }
        self.seq = self.seq.wrapping_add(1);
        self.last_time = self.last_time.max(log_time);
        let widen = |b: Option<(u64, u64)>| match b {
            None => Some((log_time, log_time)),
            Some((s, e)) => Some((s.min(log_time), e.max(log_time))),
        };
        self.times = widen(self.times);
        self.chunk_times = widen(self.chunk_times);
        let c = &mut self.channels[id as usize - 1];
        c.count += 1;
        c.index.push((log_time, self.chunk.len() as u64));
        let mut head = [0u8; MESSAGE_HEAD];
        head[0] = op::MESSAGE;
        head[1..9].copy_from_slice(&((MESSAGE_HEAD - 9 + data.len()) as u64).to_le_bytes());
        head[9..11].copy_from_slice(&id.to_le_bytes());
        head[11..15].copy_from_slice(&self.seq.to_le_bytes());
        head[15..23].copy_from_slice(&log_time.to_le_bytes());
        head[23..31].copy_from_slice(&log_time.to_le_bytes());
        self.chunk.extend_from_slice(&head);
        self.chunk.extend_from_slice(data);
        Ok(())
    }

    /// Writes the open chunk and its message indexes, if a chunk is open.
    fn finish_chunk(&mut self) -> std::io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let offset = self.written;
        let (start_time, end_time) = self.chunk_times.take().unwrap_or((0, 0));
        let size = self.chunk.len() as u64;
        let mut records_crc = Hasher::new();
        records_crc.update(&self.chunk);
        let crc = records_crc.clone().finalize();
        let mut head = std::mem::take(&mut self.scratch);
        head.clear();
        head.push(op::CHUNK);
        head.extend_from_slice(&(8 + 8 + 8 + 4 + 4 + 8 + size).to_le_bytes());
        for v in [start_time, end_time, size] {
            head.extend_from_slice(&v.to_le_bytes());
        }
        head.extend_from_slice(&crc.to_le_bytes());
        mcap_string(&mut head, "");
        head.extend_from_slice(&size.to_le_bytes());
        // The data section's CRC: the head's bytes, then the records' already hashed.
        self.data_crc.update(&head);
        self.data_crc.combine(&records_crc);
        let length = head.len() as u64 + size;
        let chunk = std::mem::take(&mut self.chunk);
        let wrote = self
            .put(&head, false)
            .and_then(|()| self.put(&chunk, false));
        self.chunk = chunk;
        self.chunk.clear();
        wrote?;
        // The message indexes, in the order of the channels' ids.
        head.clear();
        let indexes_at = self.written;
        let mut message_index_offsets = Vec::new();
        for c in self.channels.iter_mut().filter(|c| !c.index.is_empty()) {
            message_index_offsets.push((c.id, indexes_at + head.len() as u64));
            record(&mut head, op::MESSAGE_INDEX, |o| {
                o.extend_from_slice(&c.id.to_le_bytes());
                o.extend_from_slice(&((c.index.len() * 16) as u32).to_le_bytes());
                for (t, at) in c.index.drain(..) {
                    o.extend_from_slice(&t.to_le_bytes());
                    o.extend_from_slice(&at.to_le_bytes());
                }
            });
        }
        let wrote = self.put(&head, true);
        self.chunk_indexes.push(ChunkIndex {
            start_time,
            end_time,
            offset,
            length,
            message_index_offsets,
            message_index_length: head.len() as u64,
            size,
        });
        self.scratch = head;
        wrote
    }

    /// Writes `summary` on `/summary` at the last log time and closes the file: the last chunk,
    /// the data section's end, the summary, its offsets and the footer.
    pub fn finish(mut self, summary: &serde_json::Value) -> std::io::Result<()> {
        let last = self.last_time;
        let msg = super::summary_message(last, summary);
        self.write(Topic::Summary, last, &msg)?;
        self.close()
    }

    fn close(&mut self) -> std::io::Result<()> {
        self.closed = true;
        self.finish_chunk()?;
        let mut out = Vec::new();
        let crc = self.data_crc.clone().finalize();
        record(&mut out, op::DATA_END, |o| {
            o.extend_from_slice(&crc.to_le_bytes())
        });
        let summary_start = self.written + out.len() as u64;
        let at = |out: &Vec<u8>| summary_start + (out.len() - 13) as u64;
        let mut groups = Vec::new();
        let mut group =
            |out: &Vec<u8>, op: u8, start: u64| groups.push((op, start, at(out) - start));
        // `out` holds the data end's 13 bytes before the summary.
        if !self.schemas.is_empty() {
            let start = at(&out);
            for &(id, name) in &self.schemas {
                schema_record(&mut out, id, name, &self.schema_data);
            }
            group(&out, op::SCHEMA, start);
        }
        let channels = || self.channels.iter().filter(|c| c.id != 0);
        if channels().next().is_some() {
            let start = at(&out);
            for c in channels() {
                channel_record(&mut out, c.id, c.schema_id, c.topic);
            }
            group(&out, op::CHANNEL, start);
        }
        let start = at(&out);
        let (first, last) = self.times.unwrap_or((0, 0));
        let counted = || self.channels.iter().filter(|c| c.count > 0);
        record(&mut out, op::STATISTICS, |o| {
            o.extend_from_slice(&counted().map(|c| c.count).sum::<u64>().to_le_bytes());
            o.extend_from_slice(&(self.schemas.len() as u16).to_le_bytes());
            o.extend_from_slice(&(channels().count() as u32).to_le_bytes());
            o.extend_from_slice(&0u32.to_le_bytes());
            o.extend_from_slice(&0u32.to_le_bytes());
            o.extend_from_slice(&(self.chunk_indexes.len() as u32).to_le_bytes());
            o.extend_from_slice(&first.to_le_bytes());
            o.extend_from_slice(&last.to_le_bytes());
            let counts: Vec<(u16, u64)> = counted().map(|c| (c.id, c.count)).collect();
            int_map(o, counts.into_iter());
        });
        group(&out, op::STATISTICS, start);
        if !self.chunk_indexes.is_empty() {
            let start = at(&out);
            for c in &self.chunk_indexes {
                record(&mut out, op::CHUNK_INDEX, |o| {
                    for v in [c.start_time, c.end_time, c.offset, c.length] {
                        o.extend_from_slice(&v.to_le_bytes());
                    }
                    int_map(o, c.message_index_offsets.iter().copied());
                    o.extend_from_slice(&c.message_index_length.to_le_bytes());
                    mcap_string(o, "");
                    o.extend_from_slice(&c.size.to_le_bytes());
                    o.extend_from_slice(&c.size.to_le_bytes());
                });
            }
            group(&out, op::CHUNK_INDEX, start);
        }
        let offsets_start = at(&out);
        for (op, start, length) in groups {
            record(&mut out, op::SUMMARY_OFFSET, |o| {
                o.push(op);
                o.extend_from_slice(&start.to_le_bytes());
                o.extend_from_slice(&length.to_le_bytes());
            });
        }
        out.push(op::FOOTER);
        out.extend_from_slice(&20u64.to_le_bytes());
        out.extend_from_slice(&summary_start.to_le_bytes());
        out.extend_from_slice(&offsets_start.to_le_bytes());
        let summary_crc = crc32fast::hash(&out[13..]);
        out.extend_from_slice(&summary_crc.to_le_bytes());
        out.extend_from_slice(MAGIC);
        self.put(&out, false)?;
        self.sink
            .flush()
            .map_err(|e| std::io::Error::new(e.kind(), format!("writing the MCAP log: {e}")))
    }
}

/// A log dropped before [`McapLog::finish`] (a run that failed) is closed as it stands: its
/// messages so far, the summary and the footer, without `/summary`.
impl Drop for McapLog {
    fn drop(&mut self) {
        if !self.closed {
            let _ = self.close();
        }
    }
}

fn schema_record(out: &mut Vec<u8>, id: u16, name: &str, data: &[u8]) {
    record(out, op::SCHEMA, |o| {
        o.extend_from_slice(&id.to_le_bytes());
        mcap_string(o, name);
        mcap_string(o, ENCODING);
        o.extend_from_slice(&(data.len() as u32).to_le_bytes());
        o.extend_from_slice(data);
    });
}

fn channel_record(out: &mut Vec<u8>, id: u16, schema_id: u16, topic: &str) {
    record(out, op::CHANNEL, |o| {
        o.extend_from_slice(&id.to_le_bytes());
        o.extend_from_slice(&schema_id.to_le_bytes());
        mcap_string(o, topic);
        mcap_string(o, ENCODING);
        // No metadata: an empty map.
        o.extend_from_slice(&0u32.to_le_bytes());
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use std::sync::{Arc, Mutex};

    /// Memory that stays readable after the log that writes into it is gone.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// What the `mcap` crate's writer writes with the log's options: `messages` on `topics`,
    /// numbered from 1 in their order.
    fn by_the_mcap_crate(topics: &[Topic], messages: &[(Topic, u64, Vec<u8>)]) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .profile("")
            .compression(None)
            .library(format!("ttfs {}", env!("CARGO_PKG_VERSION")))
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let data = super::super::schema::schema_data();
        for t in topics {
            let sid = w.add_schema(t.schema_name(), ENCODING, &data).unwrap();
            w.add_channel_with_id(t.id(), sid, t.name(), ENCODING, &BTreeMap::new())
                .unwrap();
        }
        for (i, (t, lt, d)) in messages.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: t.id(),
                sequence: i as u32 + 1,
                log_time: *lt,
                publish_time: *lt,
            };
            w.write_to_known_channel(&header, d).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    /// Steps of a run: each step's messages on most channels, of lengths that vary, some at
    /// the same log time as the step before; no message on `/policy_swaps`.
    fn steps(topics: &[Topic], n: u64) -> Vec<(Topic, u64, Vec<u8>)> {
        let mut out = Vec::new();
        let mut x = 0x2545_f491_u64;
        for k in 0..n {
            let lt = k / 3 * 10_000_000;
            for &t in topics.iter().filter(|t| **t != Topic::PolicySwaps) {
                if t == Topic::Events && k % 97 != 0 {
                    continue;
                }
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let len = 60 + (x % 400) as usize;
                out.push((t, lt, (0..len).map(|i| (x >> (i % 56)) as u8).collect()));
            }
        }
        out
    }

    /// run.mcap is what the `mcap` crate's writer writes, byte for byte, over several chunks
    /// (records, message indexes, chunk indexes, statistics, summary offsets and every CRC),
    /// whether the log is finished with its `/summary` or dropped before.
    #[test]
    fn the_log_is_what_the_mcap_crate_writes_byte_for_byte() {
        let topics: Vec<Topic> = super::super::CHANNELS
            .iter()
            .copied()
            .filter(|t| *t != Topic::Estimate)
            .collect();
        let messages = steps(&topics, 4000);
        let sink = Shared::default();
        let mut log = McapLog::new(Box::new(sink.clone()), &topics).unwrap();
        for (t, lt, d) in &messages {
            log.write(*t, *lt, d).unwrap();
        }
        let summary = serde_json::json!({"passed": true, "steps": 4000});
        log.finish(&summary).unwrap();
        let last = messages.iter().map(|m| m.1).max().unwrap();
        let mut with_summary = messages.clone();
        with_summary.push((
            Topic::Summary,
            last,
            super::super::summary_message(last, &summary),
        ));
        let ours = sink.0.lock().unwrap().clone();
        let theirs = by_the_mcap_crate(&topics, &with_summary);
        assert!(ours.len() > 3 * CHUNK_SIZE, "{} bytes", ours.len());
        let summary = mcap::Summary::read(&ours).unwrap().expect("a summary");
        assert!(summary.chunk_indexes.len() >= 3);
        if let Some(at) = ours.iter().zip(&theirs).position(|(a, b)| a != b) {
            panic!(
                "byte {at} of {} differs ({} in the crate's)",
                ours.len(),
                theirs.len()
            );
        }
        assert_eq!(ours.len(), theirs.len());

        let sink = Shared::default();
        let mut log = McapLog::new(Box::new(sink.clone()), &topics).unwrap();
        for (t, lt, d) in &messages[..1000] {
            log.write(*t, *lt, d).unwrap();
        }
        drop(log);
        assert!(*sink.0.lock().unwrap() == by_the_mcap_crate(&topics, &messages[..1000]));
    }

    /// A message on a channel the log was not started with is refused, with the channel's
    /// name.
    #[test]
    fn a_message_on_a_channel_the_log_lacks_is_refused() {
        let mut log = McapLog::new(Box::new(Shared::default()), &[Topic::State]).unwrap();
        let e = log.write(Topic::Timing, 0, &[1, 2]).unwrap_err();
        assert!(
            e.to_string().contains("the channel /timing was not among"),
            "{e}"
        );
        log.write(Topic::State, 0, &[1, 2]).unwrap();
    }
}
