//! JSON-RPC over stdin/stdout that survives bad input.
//!
//! `lsp_server::Connection::stdio` ends the connection at the first malformed message (a header
//! without `Content-Length`, a body that is not JSON); a language server must not die of one bad
//! message. This transport answers a body that is not a JSON-RPC message with a `-32700` (parse
//! error) or `-32600` (invalid request) response, skips a malformed header block, and goes on
//! reading. It ends at the end of stdin or after the `exit` notification.

use std::io::{self, BufRead, Read, Write};
use std::sync::{Arc, Mutex};
use std::thread;

use lsp_server::{Connection, Message};

/// The reader and writer threads of [`stdio`].
pub struct IoThreads {
    reader: thread::JoinHandle<()>,
    writer: thread::JoinHandle<()>,
}

impl IoThreads {
    /// Waits for both threads (after the server dropped its connection).
    pub fn join(self) {
        let _ = self.reader.join();
        let _ = self.writer.join();
    }
}

/// The largest message body read (a bigger one is skipped and answered with an error).
pub const MAX_BODY: usize = 64 << 20;

/// A connection over stdin and stdout.
pub fn stdio() -> io::Result<(Connection, IoThreads)> {
    let out = Arc::new(Mutex::new(io::stdout()));
    let (to_client, from_server) = crossbeam_channel::unbounded::<Message>();
    let (to_server, from_client) = crossbeam_channel::unbounded::<Message>();
    let writer_out = out.clone();
    let writer = thread::Builder::new().name("drape-lsp-writer".into()).spawn(move || {
        for msg in from_server {
            let Ok(text) = serde_json::to_string(&with_version(&msg)) else { continue };
            let Ok(mut w) = writer_out.lock() else { return };
            if write_frame(&mut *w, &text).is_err() {
                return;
            }
        }
    })?;
    let reader = thread::Builder::new().name("drape-lsp-reader".into()).spawn(move || {
        let stdin = io::stdin();
        let mut input = stdin.lock();
        read_loop(&mut input, &to_server, &mut |text: &str| {
            if let Ok(mut w) = out.lock() {
                let _ = write_frame(&mut *w, text);
            }
        });
    })?;
    Ok((Connection { sender: to_client, receiver: from_client }, IoThreads { reader, writer }))
}

fn with_version(msg: &Message) -> serde_json::Value {
    let mut v = serde_json::to_value(msg).unwrap_or(serde_json::Value::Null);
    if let Some(o) = v.as_object_mut() {
        o.insert("jsonrpc".into(), "2.0".into());
    }
    v
}

fn write_frame(w: &mut dyn Write, text: &str) -> io::Result<()> {
    write!(w, "Content-Length: {}\r\n\r\n", text.len())?;
    w.write_all(text.as_bytes())?;
    w.flush()
}

/// What one read produced.
#[derive(Debug)]
pub enum Frame {
    /// A message body.
    Body(Vec<u8>),
    /// A header block that cannot be used (why).
    BadHeader(String),
    /// The end of the input.
    End,
}

/// Reads one frame: headers up to an empty line, then `Content-Length` bytes. Lines may end in
/// `\r\n` or `\n`.
pub fn read_frame(r: &mut dyn BufRead) -> io::Result<Frame> {
    let mut length: Option<usize> = None;
    let mut bad: Option<String> = None;
    let mut saw_header = false;
    loop {
        let mut line = String::new();
        let mut raw = Vec::new();
        if r.read_until(b'\n', &mut raw)? == 0 {
            return Ok(Frame::End);
        }
        line.push_str(&String::from_utf8_lossy(&raw));
        let line = line.trim_end_matches(['\r', '\n']);
        if line.is_empty() {
            if !saw_header {
                continue; // stray blank lines between messages
            }
            break;
        }
        saw_header = true;
        match line.split_once(':') {
            Some((name, value)) if name.trim().eq_ignore_ascii_case("content-length") => {
                match value.trim().parse::<usize>() {
                    Ok(n) => length = Some(n),
                    Err(_) => bad = Some(format!("bad Content-Length `{}`", value.trim())),
                }
            }
            Some(_) => {}
            None => bad = Some(format!("malformed header line `{}`", crate::clip(line, 80))),
        }
    }
    if let Some(why) = bad {
        return Ok(Frame::BadHeader(why));
    }
    let Some(n) = length else { return Ok(Frame::BadHeader("no Content-Length header".into())) };
    if n > MAX_BODY {
        io::copy(&mut r.take(n as u64), &mut io::sink())?;
        return Ok(Frame::BadHeader(format!("a message of {n} bytes (at most {MAX_BODY})")));
    }
    let mut body = vec![0; n];
    r.read_exact(&mut body)?;
    Ok(Frame::Body(body))
}

/// The JSON-RPC error response (`id` null when the request's id cannot be read).
pub fn error_response(id: Option<serde_json::Value>, code: i32, message: &str) -> String {
    serde_json::json!({
        "jsonrpc": "2.0",
        "id": id.unwrap_or(serde_json::Value::Null),
        "error": {"code": code, "message": message},
    })
    .to_string()
}

/// Reads frames until the end of the input or `exit`, sends messages to the server, answers bad
/// ones through `reply`.
pub fn read_loop(r: &mut dyn BufRead, to_server: &crossbeam_channel::Sender<Message>, reply: &mut dyn FnMut(&str)) {
    loop {
        let frame = match read_frame(r) {
            Ok(f) => f,
            // A read error of stdin (closed, or an incomplete body at its end): nothing more comes.
            Err(_) => return,
        };
        let body = match frame {
            Frame::End => return,
            Frame::BadHeader(why) => {
                reply(&error_response(None, -32700, &format!("cannot read the message: {why}")));
                continue;
            }
            Frame::Body(b) => b,
        };
        let value: serde_json::Value = match serde_json::from_slice(&body) {
            Ok(v) => v,
            Err(e) => {
                reply(&error_response(None, -32700, &format!("the message is not JSON: {e}")));
                continue;
            }
        };
        let id = value.get("id").cloned();
        let msg: Message = match serde_json::from_value(value) {
            Ok(m) => m,
            Err(e) => {
                reply(&error_response(id, -32600, &format!("not a JSON-RPC request, response or notification: {e}")));
                continue;
            }
        };
        // A request whose id is neither an integer nor a string reads as a notification: refuse
        // it, so that the client is not left waiting for an answer.
        if matches!(msg, Message::Notification(_)) && id.as_ref().is_some_and(|i| !i.is_null()) {
            reply(&error_response(None, -32600, "a request id must be an integer or a string"));
            continue;
        }
        let exit = matches!(&msg, Message::Notification(n) if n.method == "exit");
        if to_server.send(msg).is_err() || exit {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survives_bad_frames() {
        let good = r#"{"jsonrpc":"2.0","id":1,"method":"shutdown"}"#;
        let input = format!(
            "Content-Length: 5\r\n\r\n{{bad}}Foo\r\n\r\nContent-Length: {}\n\n{}Content-Length: 3\r\n\r\n[1]Content-Length: x\r\n\r\nContent-Length: 32\r\n\r\n{{\"id\":1.5,\"method\":\"initialize\"}}",
            good.len(),
            good
        );
        let (tx, rx) = crossbeam_channel::unbounded();
        let mut replies = Vec::new();
        read_loop(&mut io::Cursor::new(input.into_bytes()), &tx, &mut |t| replies.push(t.to_string()));
        let got: Vec<Message> = rx.try_iter().collect();
        assert_eq!(got.len(), 1, "{got:?}");
        assert!(matches!(&got[0], Message::Request(r) if r.method == "shutdown"));
        assert_eq!(replies.len(), 5, "{replies:?}");
        assert!(replies[0].contains("-32700") && replies[0].contains("not JSON"), "{}", replies[0]);
        assert!(replies[1].contains("malformed header"), "{}", replies[1]);
        assert!(replies[2].contains("-32600"), "{}", replies[2]);
        assert!(replies[3].contains("bad Content-Length"), "{}", replies[3]);
        assert!(replies[4].contains("-32600") && replies[4].contains("request id"), "{}", replies[4]);
    }
}
