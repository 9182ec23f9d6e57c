//! What `check-listing` does with values no PUMA 560 location can hold and with
//! tokens too long to echo: it refuses the first (exit 2, naming the file, the
//! line, the field and the limit) and cuts the second in its message. The
//! limits and their derivation are `kinematics::listing::PLAUSIBLE`.

use probecal::kinematics::listing::{ECHO_CHARS, PLAUSIBLE};
use std::process::{Command, Output};

fn check_listing(text: &str) -> (tempfile::TempDir, std::path::PathBuf, Output) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("listing.lst");
    std::fs::write(&path, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("check-listing").arg(&path).output().unwrap();
    (dir, path, o)
}

/// `1e300` is a number, but no PUMA 560 location: it used to give "RMS inf mm"
/// and exit 0.
#[test]
fn a_coordinate_beyond_the_robots_range_is_refused() {
    let (_dir, path, o) = check_listing("loc[1] 600 100 500 0 90 0\n#loc[1] 0 -90 90 0 0 0\nloc[2] 1e300 100 500 0 90 0\n#loc[2] 0 -90 90 0 0 0\n");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let limit = format!("±{} mm", PLAUSIBLE.cartesian_mm);
    assert!(err.contains(&format!("bad listing {}", path.display())) && err.contains("line 3: loc[2]: X is 1e300") && err.contains(&limit), "{err}");
    assert!(!err.contains("inf"), "{err}");
}

/// A joint angle of a precision point beyond one turn is refused the same way.
#[test]
fn a_joint_beyond_one_turn_is_refused() {
    let (_dir, _path, o) = check_listing("p 600 100 500 0 90 0\n#p 0 -90 90 0 4000 0\n");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("line 2: #p: J5 is 4000") && err.contains(&format!("±{}°", PLAUSIBLE.angle_deg)), "{err}");
}

/// A 10 MB token is not echoed whole: the message holds its first
/// `ECHO_CHARS` characters and says how long it was.
#[test]
fn a_huge_token_is_cut_in_the_message() {
    let huge = "9".repeat(10_000_000) + "x";
    // A bad number, a bad name, and a name on a line with too few values.
    let name = format!("p{huge}");
    for (text, token) in [(format!("p 1 2 {huge} 4 5 6\n"), &huge), (format!("{huge} 1 2 3 4 5 6\n"), &huge), (format!("{name} 1 2 3\n"), &name)] {
        let (_dir, _path, o) = check_listing(&text);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}", &err[..err.len().min(500)]);
        assert!(err.len() < 1000, "{} bytes of error: {}…", err.len(), &err[..500]);
        assert!(err.contains(&format!("{}… ({} bytes)", &token[..ECHO_CHARS], token.len())), "{err}");
    }
}
