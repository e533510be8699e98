//! TensorBoard event files of scalars, written and read without TensorFlow.
//!
//! An event file is a sequence of TFRecords, each
//! `length: u64 LE · masked_crc32c(length bytes): u32 LE · data · masked_crc32c(data): u32 LE`,
//! where `masked(c) = ((c >> 15) | (c << 17)) + 0xa282_ead8` (wrapping) and CRC-32C is the
//! Castagnoli polynomial (reflected 0x82F6_3B78). Each record's data is a protobuf `Event`
//! (tensorflow/core/util/event.proto): `wall_time` (field 1, double), `step` (field 2, int64),
//! and either `file_version` (field 3, string, `brain.Event:2` in the first record) or
//! `summary` (field 5), a `Summary` of repeated `Value`s (field 1), each a `tag` (field 1,
//! string) and a `simple_value` (field 2, float). TensorBoard, `tensorboard.backend`'s
//! `EventAccumulator` and `wandb sync` read these files; a file's name must contain
//! `tfevents`.

use std::io::Write;
use std::path::{Path, PathBuf};

/// CRC-32C (Castagnoli) of `bytes`.
pub fn crc32c(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut table = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 == 1 { 0x82F6_3B78 ^ (c >> 1) } else { c >> 1 };
                k += 1;
            }
            table[i] = c;
            i += 1;
        }
        table
    };
    !bytes.iter().fold(!0u32, |c, b| TABLE[((c ^ u32::from(*b)) & 0xff) as usize] ^ (c >> 8))
}

fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn length_delimited(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    varint(out, (field << 3) | 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// One `Event`: wall time, step and either the file version or a summary of scalars.
fn event(wall_time: f64, step: i64, file_version: Option<&str>, scalars: &[(&str, f32)]) -> Vec<u8> {
    let mut e = Vec::new();
    e.push(0x09); // field 1, 64-bit
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(0x10); // field 2, varint
    varint(&mut e, step as u64);
    if let Some(v) = file_version {
        length_delimited(&mut e, 3, v.as_bytes());
    }
    if !scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut v = Vec::new();
            length_delimited(&mut v, 1, tag.as_bytes());
            v.push(0x15); // field 2, 32-bit
            v.extend_from_slice(&value.to_le_bytes());
            length_delimited(&mut summary, 1, &v);
        }
        length_delimited(&mut e, 5, &summary);
    }
    e
}

/// Appends scalar events to one event file, each record written through at once (a crash keeps
/// every record written before it).
pub struct EventWriter {
    file: std::fs::File,
    path: PathBuf,
}

impl EventWriter {
    /// A new event file in `dir` (created if needed), named
    /// `events.out.tfevents.<unix seconds>.makrl.<pid>.<n>`, beginning with the file-version
    /// record.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        std::fs::create_dir_all(dir)?;
        let now = wall_time();
        let name = format!(
            "events.out.tfevents.{}.makrl.{}.{}",
            now as u64,
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        );
        let path = dir.join(name);
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path)?;
        let mut w = Self { file, path };
        w.record(&event(now, 0, Some("brain.Event:2"), &[]))?;
        Ok(w)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn record(&mut self, data: &[u8]) -> std::io::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut r = Vec::with_capacity(data.len() + 16);
        r.extend_from_slice(&len);
        r.extend_from_slice(&masked_crc(&len).to_le_bytes());
        r.extend_from_slice(data);
        r.extend_from_slice(&masked_crc(data).to_le_bytes());
        self.file.write_all(&r)
    }

    /// One event holding `scalars` (tag, value) at `step`. Non-finite values are written as
    /// they are (TensorBoard shows them as such).
    pub fn scalars(&mut self, step: i64, scalars: &[(&str, f32)]) -> std::io::Result<()> {
        if scalars.is_empty() {
            return Ok(());
        }
        self.record(&event(wall_time(), step, None, scalars))
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// One scalar read back from an event file.
#[derive(Clone, Debug, PartialEq)]
pub struct Scalar {
    /// The event's wall time (seconds since the Unix epoch).
    pub wall_time: f64,
    /// The event's step.
    pub step: i64,
    /// The value's tag.
    pub tag: String,
    /// The value.
    pub value: f32,
}

/// A cursor over protobuf bytes.
struct Proto<'a>(&'a [u8]);

impl<'a> Proto<'a> {
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.0.split_first().ok_or("truncated varint")?;
            self.0 = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("overlong varint".into())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if n > self.0.len() {
            return Err(format!("a field of {n} bytes with {} left", self.0.len()));
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }

    /// The next (field number, value) pair; length-delimited and fixed values as bytes.
    fn field(&mut self) -> Result<(u64, Field<'a>), String> {
        let key = self.varint()?;
        let value = match key & 7 {
            0 => Field::Varint(self.varint()?),
            1 => Field::Bytes(self.take(8)?),
            2 => {
                let n = usize::try_from(self.varint()?).map_err(|e| e.to_string())?;
                Field::Bytes(self.take(n)?)
            }
            5 => Field::Bytes(self.take(4)?),
            t => return Err(format!("wire type {t}")),
        };
        Ok((key >> 3, value))
    }
}

enum Field<'a> {
    Varint(u64),
    Bytes(&'a [u8]),
}

/// Every scalar of the event file `path`, in file order; every record's two checksums are
/// verified. The errors name the record.
pub fn read_scalars(path: &Path) -> Result<Vec<Scalar>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut rest = bytes.as_slice();
    let mut out = Vec::new();
    let mut index = 0usize;
    while !rest.is_empty() {
        let bad = |what: &str| format!("{}: record {index}: {what}", path.display());
        if rest.len() < 12 {
            return Err(bad("truncated header"));
        }
        let (len_bytes, after) = rest.split_at(8);
        let crc = u32::from_le_bytes(after[..4].try_into().map_err(|_| bad("header"))?);
        if crc != masked_crc(len_bytes) {
            return Err(bad("length checksum"));
        }
        let len = usize::try_from(u64::from_le_bytes(len_bytes.try_into().map_err(|_| bad("header"))?))
            .map_err(|_| bad("length"))?;
        let after = &after[4..];
        if after.len() < len.saturating_add(4) {
            return Err(bad("truncated data"));
        }
        let (data, after) = after.split_at(len);
        if u32::from_le_bytes(after[..4].try_into().map_err(|_| bad("footer"))?) != masked_crc(data) {
            return Err(bad("data checksum"));
        }
        rest = &after[4..];
        let (mut wall_time, mut step) = (0.0, 0i64);
        let mut summary = None;
        let mut event = Proto(data);
        while !event.0.is_empty() {
            match event.field().map_err(|e| bad(&e))? {
                (1, Field::Bytes(b)) if b.len() == 8 => {
                    wall_time = f64::from_le_bytes(b.try_into().unwrap_or_default())
                }
                (2, Field::Varint(v)) => step = v as i64,
                (5, Field::Bytes(b)) => summary = Some(b),
                _ => {}
            }
        }
        if let Some(summary) = summary {
            let mut s = Proto(summary);
            while !s.0.is_empty() {
                if let (1, Field::Bytes(value)) = s.field().map_err(|e| bad(&e))? {
                    let (mut tag, mut v) = (String::new(), None);
                    let mut value = Proto(value);
                    while !value.0.is_empty() {
                        match value.field().map_err(|e| bad(&e))? {
                            (1, Field::Bytes(t)) => tag = String::from_utf8_lossy(t).into_owned(),
                            (2, Field::Bytes(b)) if b.len() == 4 => {
                                v = Some(f32::from_le_bytes(b.try_into().unwrap_or_default()))
                            }
                            _ => {}
                        }
                    }
                    if let Some(value) = v {
                        out.push(Scalar { wall_time, step, tag, value });
                    }
                }
            }
        }
        index += 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_values() {
        // the CRC catalogue's check value, and RFC 3720 B.4's 32 zero bytes and 32 0xff bytes
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xffu8; 32]), 0x62A8_AB43);
    }

    #[test]
    fn scalars_read_back_and_damage_is_caught() {
        let dir = std::env::temp_dir().join(format!("makrl-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = EventWriter::create(&dir).unwrap();
        w.scalars(3, &[("train/return/agent_0", -1.5), ("train/steps", 25.0)]).unwrap();
        w.scalars(300_000_000_000, &[("x", f32::MIN_POSITIVE)]).unwrap();
        let path = w.path().to_path_buf();
        assert!(path.file_name().unwrap().to_string_lossy().starts_with("events.out.tfevents."));
        let got = read_scalars(&path).unwrap();
        let brief: Vec<_> = got.iter().map(|s| (s.step, s.tag.as_str(), s.value)).collect();
        assert_eq!(
            brief,
            [(3, "train/return/agent_0", -1.5), (3, "train/steps", 25.0), (300_000_000_000, "x", f32::MIN_POSITIVE)]
        );
        assert!(got.iter().all(|s| s.wall_time > 1.6e9));
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 9] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert!(read_scalars(&path).unwrap_err().contains("data checksum"));
        std::fs::write(&path, &bytes[..n - 3]).unwrap();
        assert!(read_scalars(&path).unwrap_err().contains("truncated"));
        let _ = std::fs::remove_dir_all(dir);
    }
}
