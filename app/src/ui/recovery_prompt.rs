//! Crash recovery in the window: the start-up question "Recover the unsaved sculpt of NAME
//! from TIME?", the recovery's load, and the autosave's tick each frame.
//!
//! A thin layer: the files, their checks and the autosave are
//! [`document::recovery`](crate::document::recovery) and
//! [`document::autosave`](crate::document::autosave); this only asks, and hands the app a
//! recovered session or a line for the status bar.

use crate::document::autosave::{Autosave, Config, Event};
use crate::document::recovery::{self, Found, RecoveryError};
use crate::document::session::Session;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::{Instant, SystemTime};

/// What to do about recovery files at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Ask about each, newest first.
    Ask,
    /// Recover the newest without asking (`--recover`).
    Newest,
}

/// What the app is handed.
pub enum Outcome {
    /// A recovered sculpt to open, with the status line to show.
    Recovered(Box<Session>, String),
    /// A status line (an error, when the flag says so).
    Message(String, bool),
}

/// A recovery being read on a worker thread.
struct Load {
    name: String,
    result: Receiver<Result<Session, RecoveryError>>,
}

/// See the module docs.
pub struct Recovery {
    /// The open session's autosave.
    pub autosave: Autosave,
    /// Files still to ask about, newest first.
    offers: Vec<Found>,
    load: Option<Load>,
    /// Messages from start-up, handed out on the first frame.
    pending: Vec<Outcome>,
    focus_asked: bool,
}

impl Recovery {
    /// No autosave and no questions (tests of the rest of the window).
    pub fn off() -> Self {
        Self::with_offers(Config::off(), Vec::new())
    }

    fn with_offers(config: Config, offers: Vec<Found>) -> Self {
        Self {
            autosave: Autosave::new(config),
            offers,
            load: None,
            pending: Vec::new(),
            focus_asked: false,
        }
    }

    /// Looks for recovery files in `config`'s folder (damaged ones are set aside and
    /// reported, on stderr too) and asks about them, or recovers the newest.
    pub fn start(config: Config, start: Start) -> Self {
        let (found, errors) = config
            .dir
            .as_deref()
            .map(recovery::scan)
            .unwrap_or_default();
        let mut this = Self::with_offers(config, found);
        for e in errors {
            eprintln!("{e}");
            this.pending.push(Outcome::Message(e.to_string(), true));
        }
        if start == Start::Newest && !this.offers.is_empty() {
            let newest = this.offers.remove(0);
            this.recover(newest);
        }
        this
    }

    /// Whether a question is up or a recovery is loading (the app then leaves the mesh be).
    pub fn is_busy(&self) -> bool {
        self.load.is_some() || !self.offers.is_empty()
    }

    /// Whether a recovery is loading.
    pub fn is_loading(&self) -> bool {
        self.load.is_some()
    }

    /// A warning for the status bar on the first frame (a bad setting, say).
    pub fn warn(&mut self, text: String) {
        self.pending.push(Outcome::Message(text, true));
    }

    fn recover(&mut self, found: Found) {
        let (tx, rx) = channel();
        let name = found.snapshot.source.name();
        std::thread::spawn(move || {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                recovery::open(&found, &mut |_| {})
            }));
            let result = result.unwrap_or_else(|_| {
                Err(RecoveryError {
                    path: found.path.clone(),
                    problem: recovery::Problem::Damaged(
                        "Kelvin Sculpt failed while applying it (a bug)".into(),
                    ),
                    set_aside: None,
                })
            });
            let _ = tx.send(result);
        });
        self.load = Some(Load { name, result: rx });
    }

    /// One frame: the question (if any), the recovery's load, and the autosave of `session`.
    pub fn frame(&mut self, ctx: &egui::Context, session: Option<&Session>) -> Option<Outcome> {
        if !self.pending.is_empty() {
            return Some(self.pending.remove(0));
        }
        if let Some(outcome) = self.poll_load(ctx) {
            return Some(outcome);
        }
        if self.load.is_some() {
            // one thing at a time: the next question waits for this recovery's outcome
            return None;
        }
        if let Some(outcome) = self.ask(ctx) {
            return Some(outcome);
        }
        let session = session?;
        let now = Instant::now();
        let event = self.autosave.tick(session, now);
        if let Some(wait) = self.autosave.next_due(session, now) {
            ctx.request_repaint_after(wait);
        }
        match event? {
            Event::Failed(e) => Some(Outcome::Message(e, true)),
            Event::Started | Event::Written { .. } => None,
        }
    }

    fn poll_load(&mut self, ctx: &egui::Context) -> Option<Outcome> {
        let load = self.load.as_ref()?;
        let result = match load.result.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => {
                ctx.request_repaint_after(std::time::Duration::from_millis(30));
                egui::Modal::new(egui::Id::unique("kelvin recovery loading")).show(ctx, |ui| {
                    ui.horizontal(|ui| {
                        ui.spinner();
                        ui.label(format!("Recovering the sculpt of {}…", load.name));
                    });
                });
                return None;
            }
            Err(TryRecvError::Disconnected) => {
                let text = format!("recovering {} failed", load.name);
                self.load = None;
                return Some(Outcome::Message(text, true));
            }
        };
        let name = std::mem::take(&mut self.load.as_mut()?.name);
        self.load = None;
        Some(match result {
            Ok(session) => {
                // the rest waits for the next start: recovering another would replace this
                self.offers.clear();
                Outcome::Recovered(
                    Box::new(session),
                    format!("recovered the unsaved sculpt of {name}: export it to keep it"),
                )
            }
            Err(e) => {
                eprintln!("{e}");
                Outcome::Message(e.to_string(), true)
            }
        })
    }

    /// The question about the newest file not yet answered.
    fn ask(&mut self, ctx: &egui::Context) -> Option<Outcome> {
        let offer = self.offers.first()?;
        let question = format!(
            "Recover the unsaved sculpt of {} from {}?",
            offer.snapshot.source.name(),
            recovery::describe_time(offer.snapshot.saved_at, SystemTime::now())
        );
        let mut choice = None;
        egui::Modal::new(egui::Id::unique("kelvin recovery prompt")).show(ctx, |ui| {
            ui.set_max_width(460.0);
            ui.heading("Unsaved work");
            ui.label(&question);
            ui.label(
                egui::RichText::new(format!(
                    "{} vertices moved · {}",
                    offer.snapshot.num_edited(),
                    offer.path.display()
                ))
                .weak()
                .small(),
            );
            ui.add_space(6.0);
            ui.horizontal(|ui| {
                let recover = ui
                    .add(egui::Button::new("Recover").fill(ui.visuals().selection.bg_fill))
                    .on_hover_text("Enter");
                let discard = ui.button("Discard");
                if !self.focus_asked {
                    recover.request_focus();
                    self.focus_asked = true;
                }
                // Enter accepts the default, unless the other button was tabbed to
                let enter = !discard.has_focus()
                    && ui.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::Enter));
                if recover.clicked() || enter {
                    choice = Some(true);
                } else if discard.clicked() {
                    choice = Some(false);
                }
            });
        });
        // Escape or a click outside does nothing: the file must be answered for, or it could
        // be overwritten by the next autosave of the same document
        let recover = choice?;
        let offer = self.offers.remove(0);
        self.focus_asked = false;
        if recover {
            self.recover(offer);
            ctx.request_repaint();
            return None;
        }
        Some(match std::fs::remove_file(&offer.path) {
            Ok(()) => Outcome::Message(
                format!(
                    "discarded the unsaved sculpt of {}",
                    offer.snapshot.source.name()
                ),
                false,
            ),
            Err(e) => Outcome::Message(
                format!("could not remove {}: {e}", offer.path.display()),
                true,
            ),
        })
    }
}
