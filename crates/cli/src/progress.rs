//! Progress of long stages: a bar with ETA on a terminal; plain lines otherwise (a log file, a
//! cluster scheduler), one every 5 % or 30 s, so a job's log shows where it is.
//!
//! `DEMOSPEEDUP_PROGRESS=bar|plain|none` overrides the choice.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often a plain line is printed at the least, and at which share of the work.
const PLAIN_EVERY: Duration = Duration::from_secs(30);
const PLAIN_STEP_PERCENT: u64 = 5;

/// One stage's progress; shared by reference between threads.
pub struct Progress {
    bar: Option<ProgressBar>,
    plain: Option<Mutex<Plain>>,
}

struct Plain {
    what: String,
    len: u64,
    pos: u64,
    message: String,
    started: Instant,
    /// Position and time the ETA is measured from (`reset_eta`: after a resume).
    origin: (u64, Instant),
    last_line: Instant,
    /// The next multiple of PLAIN_STEP_PERCENT that prints a line.
    next_percent: u64,
}

#[derive(PartialEq)]
enum Mode {
    Bar,
    Plain,
    None,
}

fn mode() -> Mode {
    match std::env::var("DEMOSPEEDUP_PROGRESS").as_deref() {
        Ok("bar") => Mode::Bar,
        Ok("plain") => Mode::Plain,
        Ok("none") => Mode::None,
        _ if std::io::stderr().is_terminal() => Mode::Bar,
        _ => Mode::Plain,
    }
}

/// A progress display for `len` units of work named `what`.
pub fn bar(len: u64, what: &str) -> Progress {
    match mode() {
        Mode::Bar => {
            let pb = ProgressBar::new(len);
            let style = ProgressStyle::with_template(
                "{prefix:>10} [{bar:30}] {pos}/{len} {msg} (eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            pb.set_style(style);
            pb.set_prefix(what.to_string());
            Progress {
                bar: Some(pb),
                plain: None,
            }
        }
        Mode::Plain => {
            let now = Instant::now();
            Progress {
                bar: None,
                plain: Some(Mutex::new(Plain {
                    what: what.to_string(),
                    len,
                    pos: 0,
                    message: String::new(),
                    started: now,
                    origin: (0, now),
                    last_line: now,
                    next_percent: PLAIN_STEP_PERCENT,
                })),
            }
        }
        Mode::None => Progress {
            bar: None,
            plain: None,
        },
    }
}

impl Progress {
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
        self.plain(|p| p.pos += n);
    }

    pub fn set_position(&self, pos: u64) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
        }
        self.plain(|p| p.pos = pos);
    }

    pub fn set_message(&self, msg: String) {
        if let Some(p) = &self.plain {
            if let Ok(mut p) = p.lock() {
                p.message = msg.clone();
            }
        }
        if let Some(b) = &self.bar {
            b.set_message(msg);
        }
    }

    /// The ETA counts from here (work done before, e.g. restored from a checkpoint, is not rate).
    pub fn reset_eta(&self) {
        if let Some(b) = &self.bar {
            b.reset_eta();
        }
        if let Some(p) = &self.plain {
            if let Ok(mut p) = p.lock() {
                p.origin = (p.pos, Instant::now());
                p.next_percent = next_step(p.pos, p.len);
            }
        }
    }

    /// Done: the bar disappears; a plain log gets a last line with the time taken.
    pub fn finish_and_clear(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if let Some(p) = &self.plain {
            if let Ok(p) = p.lock() {
                let line = format!(
                    "{}: {}/{} done in {}",
                    p.what,
                    p.pos,
                    p.len,
                    duration(p.started.elapsed())
                );
                let _ = writeln!(std::io::stderr(), "{line}");
            }
        }
    }

    /// Updates the plain state, printing a line when a 5 % step is crossed or 30 s have passed.
    fn plain(&self, update: impl FnOnce(&mut Plain)) {
        let Some(p) = &self.plain else { return };
        let Ok(mut p) = p.lock() else { return };
        update(&mut p);
        let percent = (p.pos * 100).checked_div(p.len).unwrap_or(100);
        let now = Instant::now();
        if percent >= p.next_percent || now.duration_since(p.last_line) >= PLAIN_EVERY {
            let line = p.line(now);
            p.last_line = now;
            p.next_percent = next_step(p.pos, p.len);
            let _ = writeln!(std::io::stderr(), "{line}");
        }
    }
}

/// The next multiple of the step above `pos`'s share.
fn next_step(pos: u64, len: u64) -> u64 {
    let percent = (pos * 100).checked_div(len).unwrap_or(100);
    (percent / PLAIN_STEP_PERCENT + 1) * PLAIN_STEP_PERCENT
}

impl Plain {
    /// `label: 4800/18644 (25 %) · 121.3/s · ETA 1m54s · loss 0.41`.
    fn line(&self, now: Instant) -> String {
        let percent = (self.pos * 100).checked_div(self.len).unwrap_or(100);
        let (p0, t0) = self.origin;
        let secs = now.duration_since(t0).as_secs_f64();
        let done = self.pos.saturating_sub(p0) as f64;
        let rate = if secs > 0.0 { done / secs } else { 0.0 };
        let eta = if rate > 0.0 {
            duration(Duration::from_secs_f64(
                self.len.saturating_sub(self.pos) as f64 / rate,
            ))
        } else {
            "–".into()
        };
        let mut line = format!(
            "{}: {}/{} ({percent} %) · {} · ETA {eta}",
            self.what,
            self.pos,
            self.len,
            rate_text(rate)
        );
        if !self.message.is_empty() {
            line.push_str(" · ");
            line.push_str(&self.message);
        }
        line
    }
}

fn rate_text(per_s: f64) -> String {
    if per_s >= 10.0 || per_s == 0.0 {
        format!("{per_s:.0}/s")
    } else if per_s >= 1.0 {
        format!("{per_s:.1}/s")
    } else {
        format!("{:.1} s each", 1.0 / per_s)
    }
}

/// `42 s`, `3m05s`, `1h02m`.
fn duration(d: Duration) -> String {
    let s = d.as_secs();
    match s {
        0..60 => format!("{:.1} s", d.as_secs_f64()),
        60..3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_say_stage_share_rate_and_eta() {
        let t0 = Instant::now();
        let p = Plain {
            what: "label".into(),
            len: 200,
            pos: 50,
            message: "loss 0.41".into(),
            started: t0,
            origin: (0, t0),
            last_line: t0,
            next_percent: 5,
        };
        let line = p.line(t0 + Duration::from_secs(10));
        assert_eq!(
            line,
            "label: 50/200 (25 %) · 5.0/s · ETA 30.0 s · loss 0.41"
        );
        // After a resume the rate counts only what this run did.
        let resumed = Plain {
            origin: (40, t0),
            message: String::new(),
            ..p
        };
        assert_eq!(
            resumed.line(t0 + Duration::from_secs(20)),
            "label: 50/200 (25 %) · 2.0 s each · ETA 5m00s"
        );
        assert_eq!(next_step(0, 200), 5);
        assert_eq!(next_step(11, 200), 10);
        assert_eq!(next_step(200, 200), 105);
        assert_eq!(duration(Duration::from_secs(3725)), "1h02m");
    }
}
