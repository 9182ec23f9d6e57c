//! Serving a mock on a pseudo-terminal: the host opens the slave's device path
//! as it would a real serial port (tokio-serial, pyserial, socat, a terminal
//! program), so the demo and the tests drive the same serial code a robot does.

use crate::{Mock, ServeOptions};
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use std::io;
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::PathBuf;
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The master side of a pseudo-terminal as an async byte stream.
pub struct PtyMaster {
    fd: AsyncFd<OwnedFd>,
    /// The slave stays open here too, so that the master does not read EIO
    /// between one client closing the device and the next opening it.
    _slave: OwnedFd,
}

/// Opens a pseudo-terminal in raw mode: returns its master and the slave's path.
pub fn open_pty() -> io::Result<(PtyMaster, PathBuf)> {
    let pty = nix::pty::openpty(None, None).map_err(io::Error::from)?;
    // Raw: no echo, no line editing, no CR/LF translation — a serial line.
    let mut t = tcgetattr(&pty.slave).map_err(io::Error::from)?;
    cfmakeraw(&mut t);
    tcsetattr(&pty.slave, SetArg::TCSANOW, &t).map_err(io::Error::from)?;
    let path = nix::unistd::ttyname(&pty.slave).map_err(io::Error::from)?;
    let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL).map_err(io::Error::from)?);
    fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).map_err(io::Error::from)?;
    // SAFETY: the fd is an OwnedFd moved into the AsyncFd, which owns it until it
    // is dropped, so it stays open and is not closed behind tokio's back.
    let fd = unsafe { AsyncFd::register(pty.master) }.map_err(|e| e.into_parts().1)?;
    Ok((PtyMaster { fd, _slave: pty.slave }, path))
}

impl AsyncRead for PtyMaster {
    fn poll_read(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        loop {
            let mut guard = ready!(self.fd.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            let res = guard.try_io(|fd| {
                // SAFETY: reads into an initialised buffer of the given length.
                let n = unsafe { nix::libc::read(fd.get_ref().as_raw_fd(), unfilled.as_mut_ptr().cast(), unfilled.len()) };
                if n < 0 { Err(io::Error::last_os_error()) } else { Ok(n as usize) }
            });
            match res {
                Ok(Ok(n)) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}

impl AsyncWrite for PtyMaster {
    fn poll_write(self: Pin<&mut Self>, cx: &mut Context<'_>, data: &[u8]) -> Poll<io::Result<usize>> {
        loop {
            let mut guard = ready!(self.fd.poll_write_ready(cx))?;
            let res = guard.try_io(|fd| {
                // SAFETY: writes from a valid slice of the given length.
                let n = unsafe { nix::libc::write(fd.get_ref().as_raw_fd(), data.as_ptr().cast(), data.len()) };
                if n < 0 { Err(io::Error::last_os_error()) } else { Ok(n as usize) }
            });
            match res {
                Ok(r) => return Poll::Ready(r),
                Err(_would_block) => continue,
            }
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}

/// Serves `mock` on a new pseudo-terminal, in a task of the current tokio
/// runtime. Returns the device path to open and the task. The task serves until
/// it is aborted: clients may close and reopen the device; the controller's
/// state persists.
pub fn spawn_pty(mock: Mock, options: ServeOptions) -> io::Result<(PathBuf, tokio::task::JoinHandle<io::Result<()>>)> {
    let (master, path) = open_pty()?;
    let mock = mock.with_options(options);
    let handle = tokio::spawn(async move { mock.serve(master).await });
    Ok((path, handle))
}
