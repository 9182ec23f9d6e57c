//! Session capture (`--capture FILE`, format in `protocols/capture.md`): every
//! byte in both directions with its time offset, after a header naming the port
//! settings and the probecal version. [`Capturing`] wraps any transport and
//! writes each chunk as it passes, so a capture survives the process being
//! killed; [`CaptureFile::load`] reads one back, keeping what came before a
//! truncation or corruption.

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::Instant;

use super::transport::SerialSettings;

/// The format's name and version, in every header.
pub const FORMAT: &str = "probecal-capture";
pub const VERSION: u32 = 1;

/// The first line of a capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureHeader {
    pub format: String,
    pub version: u32,
    /// The probecal version that wrote it.
    pub probecal: String,
    /// The line's name (a device path, or a description of another stream).
    pub port: String,
    /// The serial settings, when the line is a serial port.
    #[serde(default)]
    pub serial: Option<SerialSettings>,
    /// Wall-clock start, milliseconds since the Unix epoch (for people; replay
    /// uses only the offsets).
    pub started_unix_ms: u64,
}

impl CaptureHeader {
    pub fn new(port: impl Into<String>, serial: Option<SerialSettings>) -> Self {
        let started_unix_ms = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis() as u64).unwrap_or(0);
        CaptureHeader { format: FORMAT.into(), version: VERSION, probecal: env!("CARGO_PKG_VERSION").into(), port: port.into(), serial, started_unix_ms }
    }
}

/// Which way bytes went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// Host to controller.
    #[serde(rename = "h")]
    Host,
    /// Controller to host.
    #[serde(rename = "c")]
    Controller,
}

/// One chunk of bytes as it passed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// Since the capture started.
    pub at: Duration,
    pub direction: Direction,
    pub bytes: Vec<u8>,
}

/// A record line as stored: the bytes as a string of code points U+0000–U+00FF,
/// one per byte, so that the file stays readable (`"WHERE\r"`) and any byte
/// survives JSON.
#[derive(Serialize, Deserialize)]
struct RecordLine {
    t_us: u64,
    d: Direction,
    b: String,
}

fn bytes_to_text(bytes: &[u8]) -> String {
    bytes.iter().map(|b| char::from(*b)).collect()
}

fn text_to_bytes(text: &str) -> Option<Vec<u8>> {
    text.chars().map(|c| u8::try_from(u32::from(c)).ok()).collect()
}

/// A capture that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("capture {path}: {source}")]
pub struct CaptureWriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Where a capture stops being readable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("capture {path}, line {line}: {reason}")]
pub struct CaptureReadError {
    pub path: String,
    /// 1-based line of the file.
    pub line: usize,
    pub reason: String,
}

/// Writes records to a file as they come, each line written through at once.
pub struct CaptureWriter {
    file: File,
    path: PathBuf,
    start: Instant,
}

impl CaptureWriter {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>, header: &CaptureHeader) -> Result<Self, CaptureWriteError> {
        let path = path.as_ref().to_path_buf();
        let fail = |source| CaptureWriteError { path: path.clone(), source };
        let mut file = File::create(&path).map_err(fail)?;
        let line = serde_json::to_string(header).map_err(|e| fail(e.into()))?;
        writeln!(file, "{line}").map_err(fail)?;
        Ok(CaptureWriter { file, path, start: Instant::now() })
    }

    /// Appends one record. One `write` per record: a kill loses at most the
    /// record being written, and the reader reports that line as truncated.
    pub fn record(&mut self, direction: Direction, bytes: &[u8]) -> std::io::Result<()> {
        if bytes.is_empty() {
            return Ok(());
        }
        let t_us = self.start.elapsed().as_micros() as u64;
        let mut line = serde_json::to_string(&RecordLine { t_us, d: direction, b: bytes_to_text(bytes) }).map_err(std::io::Error::other)?;
        line.push('\n');
        self.file.write_all(line.as_bytes())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Forces the file to disk (the records are already in the OS's hands).
    pub fn sync(&self) -> std::io::Result<()> {
        self.file.sync_data()
    }
}

/// A transport that records everything passing through it.
pub struct Capturing<S> {
    inner: S,
    writer: CaptureWriter,
}

impl<S> Capturing<S> {
    pub fn new(inner: S, writer: CaptureWriter) -> Self {
        Capturing { inner, writer }
    }

    pub fn into_parts(self) -> (S, CaptureWriter) {
        (self.inner, self.writer)
    }

    fn failed(&self, e: std::io::Error) -> std::io::Error {
        // A capture that cannot be written stops the session rather than leave
        // a record with holes in it.
        std::io::Error::new(e.kind(), format!("capture {}: {e}", self.writer.path.display()))
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Capturing<S> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if let Poll::Ready(Ok(())) = r {
            let got = buf.filled()[before..].to_vec();
            if let Err(e) = self.writer.record(Direction::Controller, &got) {
                return Poll::Ready(Err(self.failed(e)));
            }
        }
        r
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Capturing<S> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        if let Poll::Ready(Ok(n)) = r {
            if let Err(e) = self.writer.record(Direction::Host, &buf[..n]) {
                return Poll::Ready(Err(self.failed(e)));
            }
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// A capture read back.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureFile {
    pub header: CaptureHeader,
    pub records: Vec<Record>,
    /// Where the file stopped being readable, if it did; `records` holds
    /// everything before that line.
    pub damage: Option<CaptureReadError>,
}

impl CaptureFile {
    /// Reads a capture. An unreadable header is an error; a bad record line
    /// ends the records there and is reported in [`CaptureFile::damage`].
    pub fn load(path: impl AsRef<Path>) -> Result<CaptureFile, CaptureReadError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let file = File::open(path).map_err(|e| CaptureReadError { path: name.clone(), line: 0, reason: format!("cannot open: {e}") })?;
        Self::read(BufReader::new(file), &name)
    }

    /// Reads a capture from any reader; `name` is used in errors.
    pub fn read(mut reader: impl BufRead, name: &str) -> Result<CaptureFile, CaptureReadError> {
        let err = |line: usize, reason: String| CaptureReadError { path: name.to_string(), line, reason };
        let mut text = Vec::new();
        let header = match reader.read_until(b'\n', &mut text) {
            Ok(0) => return Err(err(1, "empty file: no header".into())),
            Ok(_) => {
                let h: CaptureHeader = serde_json::from_slice(&text).map_err(|e| err(1, format!("bad header: {e}")))?;
                if h.format != FORMAT {
                    return Err(err(1, format!("not a probecal capture (format {:?})", h.format)));
                }
                if h.version != VERSION {
                    return Err(err(1, format!("capture format version {} (this probecal reads {VERSION})", h.version)));
                }
                h
            }
            Err(e) => return Err(err(1, e.to_string())),
        };
        let mut records = Vec::new();
        let mut damage = None;
        let mut last_at = Duration::ZERO;
        for line_no in 2.. {
            text.clear();
            match reader.read_until(b'\n', &mut text) {
                Ok(0) => break,
                Ok(_) => {}
                Err(e) => {
                    damage = Some(err(line_no, e.to_string()));
                    break;
                }
            }
            if text.last() != Some(&b'\n') {
                damage = Some(err(line_no, "truncated record (no line end): the capture was cut off here".into()));
                break;
            }
            let rec: RecordLine = match serde_json::from_slice(&text) {
                Ok(r) => r,
                Err(e) => {
                    damage = Some(err(line_no, format!("corrupt record: {e}")));
                    break;
                }
            };
            let Some(bytes) = text_to_bytes(&rec.b) else {
                damage = Some(err(line_no, "corrupt record: a character above U+00FF is not a byte".into()));
                break;
            };
            let at = Duration::from_micros(rec.t_us);
            if at < last_at {
                damage = Some(err(line_no, format!("time offset {} µs goes back from {} µs", rec.t_us, last_at.as_micros())));
                break;
            }
            last_at = at;
            records.push(Record { at, direction: rec.d, bytes });
        }
        Ok(CaptureFile { header, records, damage })
    }

    /// All bytes one way, in order.
    pub fn stream(&self, direction: Direction) -> Vec<u8> {
        self.records.iter().filter(|r| r.direction == direction).flat_map(|r| r.bytes.iter().copied()).collect()
    }
}

impl<S> Capturing<S> {
    /// Wraps `inner`, recording into a new capture at `path`.
    pub fn create(inner: S, path: impl AsRef<Path>, header: &CaptureHeader) -> Result<Self, CaptureWriteError> {
        Ok(Capturing::new(inner, CaptureWriter::create(path, header)?))
    }
}
