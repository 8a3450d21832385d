//! `cornell-data label` as a user starts it: the binary on a loopback port prints its address
//! and serves the page and the dataset; it refuses to listen beyond loopback unless told.
//! (The service itself is tested in crates/labeller/tests.)

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};

#[test]
fn label_serves_the_page_on_loopback_and_says_where() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    test_support::copy_dir(
        &test_support::workspace_root().join("data/cornell-synth"),
        &data,
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .args([
            "label",
            "--dataset",
            data.to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("labelling 40 images of "), "{line}");
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|rest| rest.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    let mut c = std::net::TcpStream::connect(&addr).unwrap();
    write!(
        c,
        "GET /api/dataset HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut answer = String::new();
    c.read_to_string(&mut answer).unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(answer.contains("\"pcd0139\""), "{answer}");
}

#[test]
fn label_will_not_listen_beyond_loopback_unless_told() {
    let out = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .args(["label", "--listen", "0.0.0.0:0"])
        .current_dir(test_support::workspace_root())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not a loopback address") && err.contains("--allow-remote"),
        "{err}"
    );
}
