//! Progress of long commands (`train`, `eval`, `sweep`): a bar with rate and ETA when a person
//! watches a terminal, and the plain lines of a log otherwise (files, CI, schedulers), where a
//! bar's redraws would be noise.
//!
//! The choice is made once, from whether stderr is a terminal ([`Progress::new`]); the
//! commands call the same methods either way.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// One command's progress: `position` of `total` units (episodes).
pub struct Progress {
    bar: Option<ProgressBar>,
}

impl Progress {
    /// Progress over `total` units of which `done` are already done (a resumed run), shown as
    /// a bar only when stderr is a terminal. `unit` names the units ("ep").
    pub fn new(total: u64, done: u64, unit: &str) -> Self {
        Self::with_bar(std::io::stderr().is_terminal(), total, done, unit)
    }

    /// As [`Progress::new`], with the choice made by the caller.
    pub fn with_bar(bar: bool, total: u64, done: u64, unit: &str) -> Self {
        let bar = bar.then(|| {
            let b = ProgressBar::new(total).with_position(done);
            b.set_style(
                ProgressStyle::with_template(&format!(
                    "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{rate}}  \
                     ETA {{eta}}  {{msg}}"
                ))
                .expect("a valid template")
                .with_key("rate", {
                    let unit = unit.to_string();
                    move |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                        let _ = write!(w, "{:.1} {unit}/s", state.per_sec());
                    }
                })
                .progress_chars("=> "),
            );
            // The rate is that of this session: the units done before it took no time here.
            b.reset_eta();
            b
        });
        Progress { bar }
    }

    /// True when a bar is drawn (and plain progress lines should not be printed).
    pub fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// Moves to `position`, with a short status message beside the bar.
    pub fn set(&self, position: u64, message: impl FnOnce() -> String) {
        if let Some(b) = &self.bar {
            b.set_position(position);
            b.set_message(message());
        }
    }

    /// Prints a line: above the bar when there is one, to stderr otherwise.
    pub fn line(&self, text: &str) {
        match &self.bar {
            Some(b) => b.println(text),
            None => eprintln!("{text}"),
        }
    }

    /// Draws the bar's final state and leaves it on the terminal.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
