//! A small Chrome DevTools Protocol client for `cargo xtask web-test`: one websocket to the
//! browser (`tungstenite`, blocking), commands to a page through a flattened session
//! (`Target.attachToTarget` with `flatten: true`), and the events that arrive meanwhile kept in
//! order for the caller to drain.

use serde_json::{json, Value};
use std::io::ErrorKind;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// A connection to the browser.
pub struct Cdp {
    ws: WebSocket<TcpStream>,
    next_id: u64,
    /// Events received so far and not yet drained: `(method, params, sessionId)`.
    pub events: Vec<(String, Value, Option<String>)>,
}

impl Cdp {
    /// Connects to `ws://127.0.0.1:PORT/devtools/browser/ID`.
    pub fn connect(url: &str) -> Result<Cdp, String> {
        let hostport = url
            .strip_prefix("ws://")
            .and_then(|r| r.split('/').next())
            .ok_or_else(|| format!("not a ws:// URL: {url}"))?;
        let stream =
            TcpStream::connect(hostport).map_err(|e| format!("DevTools at {hostport}: {e}"))?;
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .map_err(|e| e.to_string())?;
        // A completed depth map of a large frame is tens of MB of base64 in one message.
        let config = WebSocketConfig::default()
            .max_message_size(Some(1 << 30))
            .max_frame_size(Some(1 << 30));
        let (ws, _) = tungstenite::client::client_with_config(url, stream, Some(config))
            .map_err(|e| format!("DevTools websocket handshake: {e}"))?;
        // Short reads from now on, so that a call can keep to its own deadline.
        ws.get_ref()
            .set_read_timeout(Some(Duration::from_millis(500)))
            .map_err(|e| e.to_string())?;
        Ok(Cdp {
            ws,
            next_id: 1,
            events: Vec::new(),
        })
    }

    /// Sends `method` with `params` (to the page of `session`, or the browser) and waits up to
    /// `timeout` for its result.
    pub fn call(
        &mut self,
        session: Option<&str>,
        method: &str,
        params: Value,
        timeout: Duration,
    ) -> Result<Value, String> {
        let id = self.next_id;
        self.next_id += 1;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        self.ws
            .send(Message::text(msg.to_string()))
            .map_err(|e| format!("{method}: send: {e}"))?;
        let deadline = Instant::now() + timeout;
        loop {
            let Some(v) = self.read(deadline).map_err(|e| format!("{method}: {e}"))? else {
                return Err(format!("{method}: no answer in {} s", timeout.as_secs()));
            };
            if v.get("id").and_then(Value::as_u64) == Some(id) {
                if let Some(e) = v.get("error") {
                    return Err(format!("{method}: {e}"));
                }
                return Ok(v.get("result").cloned().unwrap_or(Value::Null));
            }
            self.keep_event(v);
        }
    }

    /// Reads events for `d`, keeping them in [`Cdp::events`].
    pub fn pump(&mut self, d: Duration) -> Result<(), String> {
        let deadline = Instant::now() + d;
        while let Some(v) = self.read(deadline)? {
            self.keep_event(v);
        }
        Ok(())
    }

    fn keep_event(&mut self, v: Value) {
        if let Some(m) = v.get("method").and_then(Value::as_str) {
            let session = v.get("sessionId").and_then(Value::as_str).map(String::from);
            let params = v.get("params").cloned().unwrap_or(Value::Null);
            self.events.push((m.to_string(), params, session));
        }
    }

    /// The next JSON message, `None` once `deadline` passes.
    fn read(&mut self, deadline: Instant) -> Result<Option<Value>, String> {
        loop {
            match self.ws.read() {
                Ok(Message::Text(t)) => {
                    return serde_json::from_str(t.as_str())
                        .map(Some)
                        .map_err(|e| format!("bad DevTools message: {e}"));
                }
                Ok(Message::Close(_)) => return Err("the browser closed DevTools".into()),
                Ok(_) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(e) => return Err(format!("DevTools websocket: {e}")),
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }
}

/// A page of the browser driven through a flattened session.
pub struct Page {
    /// The session id commands carry.
    pub session: String,
}

impl Page {
    /// Opens a new `about:blank` tab and attaches to it.
    pub fn open(cdp: &mut Cdp) -> Result<Page, String> {
        let t = Duration::from_secs(30);
        let r = cdp.call(
            None,
            "Target.createTarget",
            json!({"url": "about:blank"}),
            t,
        )?;
        let target = r["targetId"]
            .as_str()
            .ok_or("Target.createTarget: no targetId")?
            .to_string();
        let r = cdp.call(
            None,
            "Target.attachToTarget",
            json!({"targetId": target, "flatten": true}),
            t,
        )?;
        let session = r["sessionId"]
            .as_str()
            .ok_or("Target.attachToTarget: no sessionId")?
            .to_string();
        Ok(Page { session })
    }

    /// A command to this page.
    pub fn call(
        &self,
        cdp: &mut Cdp,
        method: &str,
        params: Value,
        timeout: Duration,
    ) -> Result<Value, String> {
        cdp.call(Some(&self.session), method, params, timeout)
    }

    /// `Runtime.evaluate` of `expr` by value (promises awaited); a thrown exception is an
    /// error.
    pub fn eval(&self, cdp: &mut Cdp, expr: &str, timeout: Duration) -> Result<Value, String> {
        let r = self.call(
            cdp,
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
            timeout,
        )?;
        if let Some(e) = r.get("exceptionDetails") {
            return Err(format!("evaluating {expr:?}: {}", exception_text(e)));
        }
        Ok(r["result"].get("value").cloned().unwrap_or(Value::Null))
    }
}

/// A readable line of a `Runtime.exceptionThrown` event's `exceptionDetails`.
pub fn exception_text(d: &Value) -> String {
    let desc = d["exception"]["description"].as_str();
    let text = d["text"].as_str().unwrap_or("exception");
    match desc {
        Some(desc) => format!("{text} {desc}"),
        None => text.to_string(),
    }
}

/// A readable line of a console or log event, `None` for other events.
pub fn event_line(method: &str, params: &Value) -> Option<String> {
    match method {
        "Runtime.consoleAPICalled" => {
            let args: Vec<String> = params["args"]
                .as_array()
                .map(|a| a.iter().map(remote_object_text).collect())
                .unwrap_or_default();
            Some(format!(
                "console.{}: {}",
                params["type"].as_str().unwrap_or("log"),
                args.join(" ")
            ))
        }
        "Runtime.exceptionThrown" => Some(format!(
            "uncaught: {}",
            exception_text(&params["exceptionDetails"])
        )),
        "Log.entryAdded" => {
            let e = &params["entry"];
            let url = e["url"]
                .as_str()
                .map(|u| format!(" ({u})"))
                .unwrap_or_default();
            Some(format!(
                "{} {}: {}{url}",
                e["source"].as_str().unwrap_or("log"),
                e["level"].as_str().unwrap_or(""),
                e["text"].as_str().unwrap_or("")
            ))
        }
        _ => None,
    }
}

/// A console argument as text: its value, else its description.
fn remote_object_text(o: &Value) -> String {
    match o.get("value") {
        Some(Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
        None => o["description"]
            .as_str()
            .or(o["type"].as_str())
            .unwrap_or("?")
            .to_string(),
    }
}
