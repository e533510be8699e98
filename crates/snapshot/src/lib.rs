//! Versioned, checksummed snapshots of learner state.
//!
//! A snapshot file is four parts, in this order:
//!
//! 1. the line `makrl-snapshot 1` (the magic word and the container version, [`FORMAT_VERSION`]);
//! 2. one line of JSON, the [`Header`]: what the body holds (`kind`), the version of that
//!    body's layout (`schema`), free metadata (`meta`, e.g. the scenario and algorithm a runner
//!    agent was trained on) and the body's length in bytes;
//! 3. the line `fnv1a64 <16 hexadecimal digits>`: the FNV-1a 64 checksum of line 2 (with its
//!    newline) followed by the body;
//! 4. the body: the state in CBOR (RFC 8949), exactly `body_bytes` bytes.
//!
//! `head -3 file` shows what a snapshot is without any tool. CBOR keeps JSON's data model
//! (maps with field names, tagged enums), so the body can be read by any CBOR library, and it
//! stores every `f64` with its exact bits, infinities and NaN included (JSON has neither), in
//! 3, 5 or 9 bytes (the shortest IEEE width that holds the value exactly).
//!
//! Reading checks, in order: the magic line, the container version, the header, the kind, the
//! schema version, the body length and the checksum, and only then decodes the body. A damaged
//! or truncated file is a typed [`SnapshotError`], never a panic; so is a file of another kind
//! or layout version. The checksum catches accidental damage (a torn copy, a flipped bit); it is
//! not a signature, and a snapshot should only be loaded from a source one trusts.
//!
//! [`mat`], [`mat_vec`] and [`mat_option`] are `#[serde(with = …)]` adapters for
//! `faer::Mat<f64>` and `faer::Mat<f32>`, which have no serde support of their own.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The first word of every snapshot file.
pub const MAGIC: &str = "makrl-snapshot";

/// The container version this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// What a snapshot's second line holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header<M> {
    /// What the body holds, e.g. `makrl-runner/learners`.
    pub kind: String,
    /// The version of the body's layout for that kind.
    pub schema: u32,
    /// Free metadata of the writer.
    pub meta: M,
    /// Length of the body in bytes.
    pub body_bytes: u64,
}

/// Why a snapshot could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The file does not begin with the magic line.
    #[error("not a makrl snapshot (its first line is {found:?}, expected \"{MAGIC} {FORMAT_VERSION}\")")]
    NotASnapshot {
        /// The first line found (at most 40 characters).
        found: String,
    },
    /// The container version is not the one this build reads.
    #[error("snapshot container version {found}, this build reads version {FORMAT_VERSION}")]
    FormatVersion {
        /// The version in the file.
        found: String,
    },
    /// The header line is missing or is not valid header JSON.
    #[error("damaged snapshot header: {0}")]
    Header(String),
    /// The snapshot holds another kind of state.
    #[error("the snapshot holds {found:?}, expected {expected:?}")]
    Kind {
        /// The kind in the file.
        found: String,
        /// The kind the reader asked for.
        expected: String,
    },
    /// The body's layout version is not the one this build reads.
    #[error("{kind} snapshot layout version {found}, this build reads version {supported}")]
    Schema {
        /// The snapshot's kind.
        kind: String,
        /// The layout version in the file.
        found: u32,
        /// The layout version this build reads.
        supported: u32,
    },
    /// The body is shorter or longer than the header says.
    #[error("snapshot body is {found} bytes, its header says {expected} (truncated or damaged)")]
    Length {
        /// Bytes the header announces.
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// The header and body do not match the checksum line.
    #[error("snapshot does not match its checksum (damaged): the file says {expected}, its content gives {found}")]
    Checksum {
        /// The checksum line's value.
        expected: String,
        /// The checksum of the header line and body present.
        found: String,
    },
    /// The body passed its checks but does not decode into the expected state.
    #[error("snapshot body does not decode: {0}")]
    Body(String),
    /// The state could not be encoded.
    #[error("cannot encode the snapshot: {0}")]
    Encode(String),
}

/// FNV-1a, 64 bits.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The bytes of a snapshot of `body`, of kind `kind` and layout version `schema`, with
/// metadata `meta`.
pub fn write<M: Serialize, B: Serialize + ?Sized>(
    kind: &str,
    schema: u32,
    meta: &M,
    body: &B,
) -> Result<Vec<u8>, SnapshotError> {
    let mut encoded = Vec::new();
    ciborium::into_writer(body, &mut encoded).map_err(|e| SnapshotError::Encode(e.to_string()))?;
    let header = Header { kind: kind.to_string(), schema, meta, body_bytes: encoded.len() as u64 };
    let mut header_line = serde_json::to_string(&header).map_err(|e| SnapshotError::Encode(e.to_string()))?;
    header_line.push('\n');
    let checksum = checksum(header_line.as_bytes(), &encoded);
    let mut out = format!("{MAGIC} {FORMAT_VERSION}\n{header_line}fnv1a64 {checksum}\n").into_bytes();
    out.extend_from_slice(&encoded);
    Ok(out)
}

/// The checksum line's value: FNV-1a 64 of the header line (with its newline) and the body.
fn checksum(header_line: &[u8], body: &[u8]) -> String {
    let h = body.iter().fold(fnv1a64(header_line), |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3));
    format!("{h:016x}")
}

/// Split `bytes` at the first newline.
fn line(bytes: &[u8]) -> Option<(&[u8], &[u8])> {
    let end = bytes.iter().position(|b| *b == b'\n')?;
    Some((&bytes[..end], &bytes[end + 1..]))
}

/// The header of a snapshot (its metadata as `M`) and its verified, still encoded body.
pub fn read_header<M: DeserializeOwned>(bytes: &[u8]) -> Result<(Header<M>, &[u8]), SnapshotError> {
    let not_ours = |first: &[u8]| SnapshotError::NotASnapshot {
        found: String::from_utf8_lossy(&first[..first.len().min(40)]).into_owned(),
    };
    let (first, rest) = line(bytes).ok_or_else(|| not_ours(bytes))?;
    let first_text = std::str::from_utf8(first).map_err(|_| not_ours(first))?;
    let version = first_text.strip_prefix(MAGIC).and_then(|v| v.strip_prefix(' ')).ok_or_else(|| not_ours(first))?;
    if version != FORMAT_VERSION.to_string() {
        return Err(SnapshotError::FormatVersion { found: version.chars().take(20).collect() });
    }
    let (header_line, rest) = line(rest).ok_or_else(|| SnapshotError::Header("no header line".into()))?;
    let (checksum_line, body) = line(rest).ok_or_else(|| SnapshotError::Header("no checksum line".into()))?;
    let expected = std::str::from_utf8(checksum_line)
        .ok()
        .and_then(|l| l.strip_prefix("fnv1a64 "))
        .ok_or_else(|| SnapshotError::Header("the third line is not `fnv1a64 <checksum>`".into()))?;
    let header: Header<M> = serde_json::from_slice(header_line).map_err(|e| SnapshotError::Header(e.to_string()))?;
    if header.body_bytes != body.len() as u64 {
        return Err(SnapshotError::Length { expected: header.body_bytes, found: body.len() as u64 });
    }
    let with_newline = &bytes[first.len() + 1..first.len() + 1 + header_line.len() + 1];
    let found = checksum(with_newline, body);
    if found != expected {
        return Err(SnapshotError::Checksum { expected: expected.chars().take(20).collect(), found });
    }
    Ok((header, body))
}

/// Read a snapshot of kind `kind` and layout version `schema`: its metadata and its body.
pub fn read<M: DeserializeOwned, B: DeserializeOwned>(
    bytes: &[u8],
    kind: &str,
    schema: u32,
) -> Result<(M, B), SnapshotError> {
    let (header, body) = read_header::<M>(bytes)?;
    if header.kind != kind {
        return Err(SnapshotError::Kind { found: header.kind, expected: kind.to_string() });
    }
    if header.schema != schema {
        return Err(SnapshotError::Schema { kind: header.kind, found: header.schema, supported: schema });
    }
    let state = ciborium::from_reader(body).map_err(|e| SnapshotError::Body(e.to_string()))?;
    Ok((header.meta, state))
}

/// The CBOR data model (ciborium's), in which a body can be read and edited without its
/// Rust type: e.g. by a tool that converts old layouts, or a test that damages fields.
pub use ciborium::Value;

/// The header of a snapshot (its metadata as JSON) and its verified body as a generic CBOR
/// [`Value`]. [`write()`] takes the value back, with a fresh checksum.
pub fn read_value(bytes: &[u8]) -> Result<(Header<serde_json::Value>, Value), SnapshotError> {
    let (header, body) = read_header::<serde_json::Value>(bytes)?;
    let value = ciborium::from_reader(body).map_err(|e| SnapshotError::Body(e.to_string()))?;
    Ok((header, value))
}

/// The most rows or columns a stored matrix may have.
pub const MAX_MATRIX_SIDE: usize = 1 << 20;

/// A matrix as snapshots store it: its shape and its entries in column-major order.
#[derive(serde::Serialize, serde::Deserialize)]
struct MatrixForm<T> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Copy> MatrixForm<T> {
    fn of(m: &faer::Mat<T>) -> Self {
        let (rows, cols) = (m.nrows(), m.ncols());
        let mut data = Vec::with_capacity(rows * cols);
        for j in 0..cols {
            data.extend((0..rows).map(|i| m[(i, j)]));
        }
        Self { rows, cols, data }
    }

    fn into_mat<E: serde::de::Error>(self) -> Result<faer::Mat<T>, E> {
        // each side bounded too: a 0 × 2⁶³ matrix has no entries but is no matrix a learner holds
        if self.rows > MAX_MATRIX_SIDE || self.cols > MAX_MATRIX_SIDE {
            return Err(E::custom(format!(
                "a {} × {} matrix (at most {MAX_MATRIX_SIDE} rows and columns)",
                self.rows, self.cols
            )));
        }
        if self.rows.checked_mul(self.cols) != Some(self.data.len()) {
            return Err(E::custom(format!("a {} × {} matrix with {} entries", self.rows, self.cols, self.data.len())));
        }
        Ok(faer::Mat::from_fn(self.rows, self.cols, |i, j| self.data[j * self.rows + i]))
    }
}

/// `#[serde(with = "makrl_snapshot::mat")]` for a `faer::Mat<T>` field (`f64` or `f32`).
pub mod mat {
    use super::MatrixForm;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Serialize `m` as its shape and column-major entries.
    pub fn serialize<T: Copy + Serialize, S: Serializer>(m: &faer::Mat<T>, s: S) -> Result<S::Ok, S::Error> {
        MatrixForm::of(m).serialize(s)
    }

    /// Deserialize a matrix, refusing entries that do not fill its shape.
    pub fn deserialize<'de, T: Copy + Deserialize<'de>, D: Deserializer<'de>>(d: D) -> Result<faer::Mat<T>, D::Error> {
        MatrixForm::deserialize(d)?.into_mat()
    }
}

/// `#[serde(with = "makrl_snapshot::mat_vec")]` for a `Vec<faer::Mat<T>>` field (`f64` or `f32`).
pub mod mat_vec {
    use super::MatrixForm;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Serialize every matrix as its shape and column-major entries.
    pub fn serialize<T: Copy + Serialize, S: Serializer>(ms: &[faer::Mat<T>], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(ms.iter().map(MatrixForm::of))
    }

    /// Deserialize matrices, refusing any whose entries do not fill its shape.
    pub fn deserialize<'de, T: Copy + Deserialize<'de>, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<faer::Mat<T>>, D::Error> {
        Vec::<MatrixForm<T>>::deserialize(d)?.into_iter().map(MatrixForm::into_mat).collect()
    }
}

/// `#[serde(with = "makrl_snapshot::mat_option")]` for an `Option<faer::Mat<f64>>` field.
pub mod mat_option {
    use super::MatrixForm;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Serialize the matrix, if any, as its shape and column-major entries.
    pub fn serialize<S: Serializer>(m: &Option<faer::Mat<f64>>, s: S) -> Result<S::Ok, S::Error> {
        m.as_ref().map(MatrixForm::of).serialize(s)
    }

    /// Deserialize an optional matrix, refusing entries that do not fill its shape.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<faer::Mat<f64>>, D::Error> {
        Option::<MatrixForm<f64>>::deserialize(d)?.map(MatrixForm::into_mat).transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct State {
        values: Vec<f64>,
        #[serde(with = "mat")]
        m: faer::Mat<f64>,
        #[serde(with = "mat_vec")]
        ms: Vec<faer::Mat<f64>>,
        #[serde(with = "mat_option")]
        none: Option<faer::Mat<f64>>,
        #[serde(with = "mat_option")]
        some: Option<faer::Mat<f64>>,
        tag: Tagged,
    }

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(tag = "kind")]
    enum Tagged {
        A { x: f64 },
        B,
    }

    fn state() -> State {
        let m = faer::Mat::from_fn(3, 2, |i, j| (i as f64 + 1.0) / (j as f64 + 3.0));
        State {
            // values no decimal text round-trips by accident, and the IEEE specials
            values: vec![
                0.1 + 0.2,
                -0.0,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MIN_POSITIVE / 8.0,
                1e308,
                0.5,
                1.0 / 3.0,
            ],
            ms: vec![m.clone(), faer::Mat::zeros(0, 4)],
            none: None,
            some: Some(faer::Mat::from_fn(1, 1, |_, _| f64::NAN)),
            m,
            tag: Tagged::A { x: std::f64::consts::PI },
        }
    }

    fn bits(s: &State) -> Vec<u64> {
        let mut out: Vec<u64> = s.values.iter().map(|v| v.to_bits()).collect();
        for m in std::iter::once(&s.m).chain(&s.ms).chain(&s.some) {
            out.push(m.nrows() as u64);
            out.push(m.ncols() as u64);
            for j in 0..m.ncols() {
                out.extend((0..m.nrows()).map(|i| m[(i, j)].to_bits()));
            }
        }
        out
    }

    #[test]
    fn round_trip_keeps_every_bit() {
        let s = state();
        let bytes = write("test/state", 3, &"meta", &s).unwrap();
        assert!(bytes.starts_with(b"makrl-snapshot 1\n{\"kind\":\"test/state\""));
        let (meta, back): (String, State) = read(&bytes, "test/state", 3).unwrap();
        assert_eq!(meta, "meta");
        assert_eq!(bits(&back), bits(&s));
        assert_eq!(back.tag, s.tag);
        assert!(back.none.is_none());
        // and writing again gives the same bytes
        assert_eq!(write("test/state", 3, &"meta", &back).unwrap(), bytes);
    }

    #[test]
    fn every_kind_of_damage_is_a_typed_error() {
        let bytes = write("test/state", 3, &"meta", &state()).unwrap();
        let read_state = |b: &[u8]| read::<String, State>(b, "test/state", 3).map(|_| ());
        assert!(matches!(read_state(b"PK\x03\x04 zip"), Err(SnapshotError::NotASnapshot { .. })));
        assert!(matches!(read_state(b""), Err(SnapshotError::NotASnapshot { .. })));
        assert!(matches!(read_state(b"makrl-snapshot 7\n{}\n"), Err(SnapshotError::FormatVersion { .. })));
        assert!(matches!(read_state(b"makrl-snapshot 1\n{\"kind\":"), Err(SnapshotError::Header(_))));
        assert!(matches!(read::<String, State>(&bytes, "other", 3), Err(SnapshotError::Kind { .. })));
        assert!(matches!(
            read::<String, State>(&bytes, "test/state", 4),
            Err(SnapshotError::Schema { found: 3, supported: 4, .. })
        ));
        // every truncation and every single flipped bit of the body
        let body_start = bytes.len() - usize::try_from(read_header::<String>(&bytes).unwrap().0.body_bytes).unwrap();
        for cut in [bytes.len() - 1, body_start + 3, body_start] {
            assert!(matches!(read_state(&bytes[..cut]), Err(SnapshotError::Length { .. })), "cut at {cut}");
        }
        // every single flipped bit anywhere: the body's and the header's are checksum errors
        for k in 0..bytes.len() {
            for bit in 0..8 {
                let mut damaged = bytes.clone();
                damaged[k] ^= 1 << bit;
                let got = read_state(&damaged);
                assert!(got.is_err(), "byte {k} bit {bit}");
                if k >= body_start {
                    assert!(matches!(got, Err(SnapshotError::Checksum { .. })), "byte {k} bit {bit}: {got:?}");
                }
            }
        }
    }

    #[test]
    fn a_body_of_the_wrong_shape_is_a_typed_error() {
        #[derive(serde::Serialize)]
        struct Bad {
            rows: usize,
            cols: usize,
            data: Vec<f64>,
        }
        #[derive(Debug, serde::Deserialize)]
        struct Holder {
            #[serde(with = "mat")]
            _m: faer::Mat<f64>,
        }
        #[derive(serde::Serialize)]
        struct BadHolder {
            _m: Bad,
        }
        let bytes = write("t", 1, &(), &BadHolder { _m: Bad { rows: 2, cols: 2, data: vec![1.0; 3] } }).unwrap();
        let err = read::<(), Holder>(&bytes, "t", 1).unwrap_err();
        assert!(matches!(&err, SnapshotError::Body(m) if m.contains("2 × 2 matrix with 3 entries")), "{err}");
        for (rows, cols) in [(usize::MAX, 2), (usize::MAX, 0), (0, 1 << 40)] {
            let bytes = write("t", 1, &(), &BadHolder { _m: Bad { rows, cols, data: vec![] } }).unwrap();
            assert!(matches!(read::<(), Holder>(&bytes, "t", 1), Err(SnapshotError::Body(_))), "{rows} × {cols}");
        }
        // a body of another type altogether
        let bytes = write("t", 1, &(), &vec![1u8, 2, 3]).unwrap();
        assert!(matches!(read::<(), Holder>(&bytes, "t", 1), Err(SnapshotError::Body(_))));
    }
}
