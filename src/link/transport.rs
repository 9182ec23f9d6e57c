//! The byte stream under the link: a serial device opened by path with
//! tokio-serial (a pseudo-terminal is a serial device path too), or any
//! `AsyncRead + AsyncWrite + Unpin` stream (in-memory duplex, TCP, a replay).

use std::fmt;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio_serial::{SerialPort, SerialPortBuilderExt};

/// Anything the link can talk over.
pub trait Transport: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> Transport for T {}

/// Parity of a serial line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    None,
    Odd,
    Even,
}

/// Flow control of a serial line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowControl {
    None,
    /// XON/XOFF.
    Software,
    /// RTS/CTS.
    Hardware,
}

/// How to open a serial port: VAL II's usual 9600 8N1 without flow control by
/// default (`../shared/reference/val2.md`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SerialSettings {
    /// Device path, e.g. `/dev/ttyUSB0` or a pseudo-terminal's `/dev/pts/3`.
    pub path: String,
    pub baud: u32,
    /// 5 to 8.
    pub data_bits: u8,
    pub parity: Parity,
    /// 1 or 2.
    pub stop_bits: u8,
    pub flow_control: FlowControl,
    /// Lock the device (TIOCEXCL) so that no other process writes to the robot
    /// while we do.
    pub exclusive: bool,
}

impl SerialSettings {
    pub fn new(path: impl Into<String>) -> Self {
        SerialSettings { path: path.into(), baud: 9600, data_bits: 8, parity: Parity::None, stop_bits: 1, flow_control: FlowControl::None, exclusive: true }
    }

    pub fn with_baud(mut self, baud: u32) -> Self {
        self.baud = baud;
        self
    }

    /// Opens the port with these settings, input and output buffers cleared so
    /// that stale bytes from before are not taken for a reply.
    pub fn open(&self) -> Result<tokio_serial::SerialStream, OpenError> {
        let fail = |reason: String| OpenError { port: self.path.clone(), reason };
        let data_bits = match self.data_bits {
            5 => tokio_serial::DataBits::Five,
            6 => tokio_serial::DataBits::Six,
            7 => tokio_serial::DataBits::Seven,
            8 => tokio_serial::DataBits::Eight,
            n => return Err(fail(format!("{n} data bits (5 to 8 are possible)"))),
        };
        let stop_bits = match self.stop_bits {
            1 => tokio_serial::StopBits::One,
            2 => tokio_serial::StopBits::Two,
            n => return Err(fail(format!("{n} stop bits (1 or 2 are possible)"))),
        };
        if self.baud == 0 {
            return Err(fail("baud rate 0".into()));
        }
        let parity = match self.parity {
            Parity::None => tokio_serial::Parity::None,
            Parity::Odd => tokio_serial::Parity::Odd,
            Parity::Even => tokio_serial::Parity::Even,
        };
        let flow = match self.flow_control {
            FlowControl::None => tokio_serial::FlowControl::None,
            FlowControl::Software => tokio_serial::FlowControl::Software,
            FlowControl::Hardware => tokio_serial::FlowControl::Hardware,
        };
        let mut port = tokio_serial::new(&self.path, self.baud)
            .data_bits(data_bits)
            .stop_bits(stop_bits)
            .parity(parity)
            .flow_control(flow)
            .open_native_async()
            .map_err(|e| fail(e.to_string()))?;
        #[cfg(unix)]
        port.set_exclusive(self.exclusive).map_err(|e| fail(format!("cannot set exclusive access: {e}")))?;
        port.clear(tokio_serial::ClearBuffer::All).map_err(|e| fail(format!("cannot clear buffers: {e}")))?;
        Ok(port)
    }
}

impl fmt::Display for SerialSettings {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parity = match self.parity {
            Parity::None => 'N',
            Parity::Odd => 'O',
            Parity::Even => 'E',
        };
        let flow = match self.flow_control {
            FlowControl::None => "none",
            FlowControl::Software => "xon/xoff",
            FlowControl::Hardware => "rts/cts",
        };
        write!(f, "{} {} {}{}{} flow {}", self.path, self.baud, self.data_bits, parity, self.stop_bits, flow)
    }
}

/// A serial port that could not be opened.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot open serial port {port}: {reason}")]
pub struct OpenError {
    pub port: String,
    pub reason: String,
}
