//! A WebDriver session (W3C WebDriver, as chromedriver speaks it) over ureq: the handful of
//! commands the browser test needs — new session, navigate, execute a script, perform
//! pointer and key actions, take a screenshot, end the session. Plain JSON over HTTP on
//! loopback; written here rather than pulling in a WebDriver crate, whose dependencies
//! (syn features among them) would rebuild most of the workspace's dependency tree.

use std::time::Duration;

use serde_json::{Value, json};

/// One browser session, ended when dropped.
pub struct Session {
    agent: ureq::Agent,
    base: String,
}

impl Session {
    /// Starts a session at the WebDriver server `driver` (`http://127.0.0.1:PORT`).
    pub fn new(driver: &str, capabilities: Value) -> Session {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(300)))
            .build()
            .into();
        let v = call(
            &agent,
            "POST",
            &format!("{driver}/session"),
            Some(json!({ "capabilities": { "alwaysMatch": capabilities } })),
        );
        let id = v["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no sessionId in {v}"))
            .to_string();
        Session {
            agent,
            base: format!("{driver}/session/{id}"),
        }
    }

    /// Opens `url`.
    pub fn goto(&self, url: &str) {
        call(
            &self.agent,
            "POST",
            &format!("{}/url", self.base),
            Some(json!({ "url": url })),
        );
    }

    /// Runs `script` (a function body; `return` gives the value) in the page.
    pub fn execute(&self, script: &str) -> Value {
        call(
            &self.agent,
            "POST",
            &format!("{}/execute/sync", self.base),
            Some(json!({ "script": script, "args": [] })),
        )
    }

    /// Performs one input source's actions (`{"type": "pointer"|"key", "id", …, "actions"}`).
    pub fn actions(&self, source: Value) {
        call(
            &self.agent,
            "POST",
            &format!("{}/actions", self.base),
            Some(json!({ "actions": [source] })),
        );
    }

    /// The page as a PNG.
    pub fn screenshot(&self) -> Vec<u8> {
        let v = call(
            &self.agent,
            "GET",
            &format!("{}/screenshot", self.base),
            None,
        );
        base64_decode(v.as_str().expect("a base64 screenshot"))
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = self.agent.delete(&self.base).call();
    }
}

/// One command; its `value`, or a panic with the driver's error.
fn call(agent: &ureq::Agent, method: &str, url: &str, body: Option<Value>) -> Value {
    let r = match (method, body) {
        ("POST", Some(b)) => agent
            .post(url)
            .header("Content-Type", "application/json")
            .send(b.to_string().as_bytes()),
        ("GET", None) => agent.get(url).call(),
        _ => unreachable!("{method}"),
    };
    let mut r = r.unwrap_or_else(|e| panic!("WebDriver {method} {url}: {e}"));
    let status = r.status().as_u16();
    let text = r.body_mut().read_to_string().unwrap();
    let v: Value =
        serde_json::from_str(&text).unwrap_or_else(|_| panic!("WebDriver {url}: {text}"));
    assert!(status == 200, "WebDriver {method} {url}: {status} {v}");
    v["value"].clone()
}

/// Standard base64 (with padding), as WebDriver sends screenshots.
fn base64_decode(s: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| !c.is_ascii_whitespace() && *c != b'=')
        .collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let n = chunk
            .iter()
            .fold(0u32, |acc, &c| (acc << 6) | u32::from(value(c)))
            << (6 * (4 - chunk.len()));
        let b = n.to_be_bytes();
        out.extend_from_slice(&b[1..chunk.len()]);
    }
    out
}

/// The decoder against RFC 4648's test vectors (section 10).
pub fn base64_decodes_rfc4648s_examples() {
    for (text, want) in [
        ("", ""),
        ("Zg==", "f"),
        ("Zm8=", "fo"),
        ("Zm9v", "foo"),
        ("Zm9vYg==", "foob"),
        ("Zm9vYmE=", "fooba"),
        ("Zm9vYmFy", "foobar"),
    ] {
        assert_eq!(base64_decode(text), want.as_bytes());
    }
}
