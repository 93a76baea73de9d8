//! A TensorBoard event-file writer for scalar summaries, written by hand (no protobuf or
//! TensorFlow dependency).
//!
//! An event file is a sequence of TFRecords, each
//! `u64 length | u32 masked_crc32c(length) | data | u32 masked_crc32c(data)` (little endian;
//! `masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8`, CRC-32C = Castagnoli), whose data is
//! a serialised `tensorboard.Event` protobuf:
//!
//! ```text
//! Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
//! Summary { repeated Value value = 1; }
//! Value   { string tag = 1; float simple_value = 2; }
//! ```
//!
//! The first record carries `file_version = "brain.Event:2"`. Fields are written in field
//! order and proto3 scalars equal to their default (a step of 0, a wall time of 0) are left
//! out, exactly as the Python protobuf runtime does, so the bytes equal those of
//! TensorBoard's own `RecordWriter` (checked in the tests against a reference file made by
//! `scripts/tensorboard_reference.py`).
//!
//! Records are appended and flushed to the OS after every [`EventWriter::flush`] (so a
//! crash of the process loses nothing flushed); [`EventWriter::close`] also fsyncs.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use rlforge_agents::error::{AgentsError, Result};

/// The `file_version` of the first event (TensorBoard's current format).
pub const FILE_VERSION: &str = "brain.Event:2";

/// The CRC-32C (Castagnoli) lookup table, reflected polynomial `0x82F63B78`.
const CRC32C_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0x82F6_3B78
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// CRC-32C of `data` (as in iSCSI, ext4 and TFRecord).
pub fn crc32c(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c = CRC32C_TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// TFRecord's masked CRC: `((c >> 15) | (c << 17)) + 0xa282ead8` of the CRC-32C.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `data` framed as one TFRecord.
pub fn tfrecord(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field (wire type 2).
fn bytes_field(out: &mut Vec<u8>, field: u32, data: &[u8]) {
    varint(out, ((field as u64) << 3) | 2);
    varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

/// One event, as protobuf bytes: `wall_time`, `step` (omitted when 0, as proto3 does),
/// then either `file_version` or a summary of `(tag, value)` scalars.
pub fn encode_event(
    wall_time: f64,
    step: i64,
    file_version: Option<&str>,
    scalars: &[(&str, f32)],
) -> Vec<u8> {
    let mut out = Vec::new();
    if wall_time.to_bits() != 0 {
        out.push(0x09); // field 1, fixed64
        out.extend_from_slice(&wall_time.to_le_bytes());
    }
    if step != 0 {
        out.push(0x10); // field 2, varint (negative int64 as 10-byte two's complement)
        varint(&mut out, step as u64);
    }
    if let Some(v) = file_version {
        bytes_field(&mut out, 3, v.as_bytes());
    }
    if !scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut val = Vec::new();
            bytes_field(&mut val, 1, tag.as_bytes());
            // `simple_value` is in a oneof, so it is written even when 0.
            val.push(0x15); // field 2, fixed32
            val.extend_from_slice(&value.to_le_bytes());
            bytes_field(&mut summary, 1, &val);
        }
        bytes_field(&mut out, 5, &summary);
    }
    out
}

/// Appends scalar events to one TensorBoard event file.
#[derive(Debug)]
pub struct EventWriter {
    file: File,
    path: PathBuf,
    pending: Vec<u8>,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<wall_time as integer seconds>.rlforge` (a new
    /// file: an existing one is an error) and writes the `file_version` event.
    pub fn create(dir: &Path, wall_time: f64) -> Result<Self> {
        let path = dir.join(format!(
            "events.out.tfevents.{}.rlforge",
            wall_time.max(0.0) as u64
        ));
        let io = |source| AgentsError::Io {
            path: path.clone(),
            source,
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(io)?;
        let mut w = Self {
            file,
            path,
            pending: Vec::new(),
        };
        w.pending.extend(tfrecord(&encode_event(
            wall_time,
            0,
            Some(FILE_VERSION),
            &[],
        )));
        w.flush()?;
        Ok(w)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queues one event with the scalars `(tag, value)` at `step` (written by [`flush`]).
    ///
    /// [`flush`]: EventWriter::flush
    pub fn add_scalars(&mut self, wall_time: f64, step: i64, scalars: &[(&str, f32)]) {
        self.pending
            .extend(tfrecord(&encode_event(wall_time, step, None, scalars)));
    }

    /// Writes the queued events to the file in one `write` (whole records only).
    pub fn flush(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(&self.pending)
            .map_err(|source| AgentsError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.pending.clear();
        Ok(())
    }

    /// Flushes and fsyncs the file.
    pub fn close(mut self) -> Result<()> {
        self.flush()?;
        self.file.sync_all().map_err(|source| AgentsError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_values() {
        // The standard check value (RFC 3720 B.4 / the CRC catalogue).
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        // RFC 3720 B.4: 32 bytes of zeros, and of 0xFF.
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
    }

    #[test]
    fn varints_and_negative_steps() {
        let mut v = Vec::new();
        varint(&mut v, 300);
        assert_eq!(v, [0xAC, 0x02]);
        let e = encode_event(0.0, -1, None, &[]);
        assert_eq!(e.len(), 11);
        assert_eq!(e[0], 0x10);
        assert_eq!(e[10], 0x01);
    }

    #[test]
    fn tensorboard_bytes_equal_the_python_reference() {
        // The table of scripts/tensorboard_reference.py.
        type Row<'a> = (f64, i64, &'a [(&'a str, f32)]);
        let events: [Row<'_>; 5] = [
            (1_700_000_000.5, 0, &[("rollout/ep_rew_mean", 0.0)]),
            (
                1_700_000_001.25,
                256,
                &[("rollout/ep_rew_mean", 22.5), ("train/loss", -0.0123)],
            ),
            (
                1_700_000_002.0,
                512,
                &[("train/approx_kl", 1.5e-3), ("train/entropy", 0.6875)],
            ),
            (
                1_700_000_003.75,
                100_000,
                &[("eval/mean_reward", 500.0), ("eval/std_reward", 0.0)],
            ),
            (1_700_000_004.0, 1 << 40, &[("big/step", -3.25)]),
        ];
        let dir = std::env::temp_dir().join(format!("rlforge-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = EventWriter::create(&dir, 1_700_000_000.0).unwrap();
        for (wall, step, scalars) in events {
            w.add_scalars(wall, step, scalars);
        }
        let path = w.path().to_path_buf();
        assert_eq!(
            path.file_name().unwrap().to_str().unwrap(),
            "events.out.tfevents.1700000000.rlforge"
        );
        w.close().unwrap();
        let ours = std::fs::read(&path).unwrap();
        let reference = include_bytes!("../tests/data/tensorboard/reference.tfevents");
        assert_eq!(ours.len(), reference.len());
        assert!(
            ours == reference,
            "bytes differ from TensorBoard's RecordWriter"
        );
        assert!(EventWriter::create(&dir, 1_700_000_000.0).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
