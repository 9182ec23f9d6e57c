//! `probecal ports`: the serial ports this machine has, as the serial library
//! finds them (`serialport::available_ports`), with what is known of each USB
//! adapter, so the right `--port` (or `PROBECAL_PORT`) can be picked.

use super::Exit;
use std::io::Write as _;
use tokio_serial::SerialPortType;

#[derive(Debug, clap::Args)]
pub struct Args {}

/// One line for a port: its device, then its kind.
pub fn describe(port: &tokio_serial::SerialPortInfo) -> String {
    let kind = match &port.port_type {
        SerialPortType::UsbPort(usb) => {
            let mut s = format!("USB {:04x}:{:04x}", usb.vid, usb.pid);
            for part in [&usb.manufacturer, &usb.product, &usb.serial_number].into_iter().flatten() {
                s += &format!(" {part}");
            }
            s
        }
        SerialPortType::PciPort => "PCI".to_string(),
        SerialPortType::BluetoothPort => "Bluetooth".to_string(),
        SerialPortType::Unknown => "serial".to_string(),
    };
    format!("{}  {kind}", port.port_name)
}

pub fn run(_: Args) -> anyhow::Result<Exit> {
    let ports = tokio_serial::available_ports().map_err(|e| anyhow::anyhow!("cannot list the serial ports: {e}"))?;
    let mut out = std::io::stdout().lock();
    if ports.is_empty() {
        // Said on stderr so that stdout stays a list of ports for scripts.
        note!("no serial ports found (a USB adapter may need its driver, or permission to read /dev)");
    }
    for p in &ports {
        writeln!(out, "{}", describe(p))?;
    }
    Ok(Exit::Success)
}
