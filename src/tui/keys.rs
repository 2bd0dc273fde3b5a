//! The capture screen's keys in one table, as gitui keeps its key list: the capture loop
//! dispatches from [`KEYS`], and the hint bar, the help overlay and the guide's key table
//! are all made from it, so the four cannot disagree.

/// A key as the capture screen sees it, independent of the terminal library.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Key {
    /// A printable character.
    Char(char),
    /// Enter.
    Enter,
    /// Backspace.
    Backspace,
    /// Escape.
    Esc,
    /// Arrow up.
    Up,
    /// Arrow down.
    Down,
    /// Control-C.
    CtrlC,
}

/// What a key does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Capture the current marker or record the typed value.
    Capture,
    /// Retake the previous entry (or the one under a CHECK).
    Retake,
    /// Select the entry above (Up) or below (Down).
    Select,
    /// Skip the current entry.
    Skip,
    /// Start re-basing, or accept its fit.
    Rebase,
    /// Cancel re-basing, trust a resumed base, or stay after `q`.
    Cancel,
    /// Keep a point that failed its check.
    Keep,
    /// Write the model and report now.
    Write,
    /// Open or close the help.
    Help,
    /// Quit (asks first while the session is unfinished).
    Quit,
    /// Quit at once.
    Interrupt,
    /// (Emulated arm) pull the cable for 1.5 s.
    Unplug,
    /// (Emulated arm) nudge the tip.
    Nudge,
    /// (Emulated arm) put the stand back where it last stood.
    RestoreBase,
}

/// Which sessions a key works in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Marker and tape sessions.
    Both,
    /// Marker sessions (an arm or typed coordinates).
    Markers,
    /// Tape sessions.
    Tape,
    /// Marker sessions on the emulated arm: practice aids.
    Emulated,
}

/// One row of the key table.
#[derive(Clone, Copy, Debug)]
pub struct Binding {
    /// What it does.
    pub action: Action,
    /// The keys that do it.
    pub keys: &'static [Key],
    /// The keys as the help and the guide name them.
    pub names: &'static str,
    /// The keys as a narrow hint bar names them.
    pub short: &'static str,
    /// The help's and the guide's sentence.
    pub help: &'static str,
    /// Where it works.
    pub scope: Scope,
}

/// Every key of the capture screen.
pub const KEYS: &[Binding] = &[
    Binding {
        action: Action::Capture,
        keys: &[Key::Enter, Key::Char(' ')],
        names: "Enter, Space, or the pedal",
        short: "Enter",
        help: "capture the marker, or record the value typed",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Retake,
        keys: &[Key::Backspace],
        names: "Backspace",
        short: "Bksp",
        help: "retake the point under a CHECK, else the previous one; while re-basing, drop the selected touch",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Keep,
        keys: &[Key::Char('k')],
        names: "k",
        short: "k",
        help: "keep the point under a CHECK: you looked, it is right",
        scope: Scope::Markers,
    },
    Binding {
        action: Action::Select,
        keys: &[Key::Up, Key::Down],
        names: "Up, Down",
        short: "↑↓",
        help: "select another entry, to retake it or go back to it",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Skip,
        keys: &[Key::Char('s')],
        names: "s",
        short: "s",
        help: "skip this entry (the morph estimates it)",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Rebase,
        keys: &[Key::Char('l')],
        names: "l",
        short: "l",
        help: "re-base before moving the arm; again to accept the fit",
        scope: Scope::Markers,
    },
    Binding {
        action: Action::Cancel,
        keys: &[Key::Esc],
        names: "Esc",
        short: "Esc",
        help: "cancel re-basing, trust a resumed base, or stay after q",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Write,
        keys: &[Key::Char('w')],
        names: "w",
        short: "w",
        help: "write the model, report and renders now",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Help,
        keys: &[Key::Char('?')],
        names: "?",
        short: "?",
        help: "open or close this help",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Quit,
        keys: &[Key::Char('q')],
        names: "q",
        short: "q",
        help: "quit (asks first while entries are left; resumable)",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Interrupt,
        keys: &[Key::CtrlC],
        names: "Ctrl-C",
        short: "^C",
        help: "quit at once (nothing is lost either)",
        scope: Scope::Both,
    },
    Binding {
        action: Action::Nudge,
        keys: &[
            Key::Char('x'),
            Key::Char('X'),
            Key::Char('y'),
            Key::Char('Y'),
            Key::Char('z'),
            Key::Char('Z'),
        ],
        names: "x X y Y z Z",
        short: "xyz",
        help: "emulated arm: nudge the tip 1 cm (-x +x -y +y -z +z)",
        scope: Scope::Emulated,
    },
    Binding {
        action: Action::Unplug,
        keys: &[Key::Char('D')],
        names: "D",
        short: "D",
        help: "emulated arm: pull its cable for 1.5 s",
        scope: Scope::Emulated,
    },
    Binding {
        action: Action::RestoreBase,
        keys: &[Key::Char('B')],
        names: "B",
        short: "B",
        help: "emulated arm: put the stand back where it last stood",
        scope: Scope::Emulated,
    },
];

/// What the screen is doing, for choosing the keys that work and the hints to show.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KeyContext {
    /// A tape session (else markers).
    pub tape: bool,
    /// The emulated arm is the source.
    pub emulated: bool,
    /// The operator types values (typed coordinates or tape).
    pub typing: bool,
    /// Something is typed and not yet recorded.
    pub input: bool,
    /// Re-basing in progress.
    pub rebasing: bool,
    /// A resumed base waits for a touch that confirms it.
    pub confirming: bool,
    /// The current entry has an outstanding CHECK.
    pub check: bool,
    /// Every entry is taken or skipped.
    pub done: bool,
    /// `q` was pressed on an unfinished session and waits for a second `q`.
    pub quitting: bool,
    /// The help overlay is open.
    pub help: bool,
}

impl Scope {
    fn applies(self, c: &KeyContext) -> bool {
        match self {
            Scope::Both => true,
            Scope::Markers => !c.tape,
            Scope::Tape => c.tape,
            Scope::Emulated => !c.tape && c.emulated,
        }
    }
}

/// The action of `key` in context `c`; `None` for a key that does nothing here (or, while
/// typing, a character that belongs to the value).
pub fn action(key: Key, c: &KeyContext) -> Option<Action> {
    if key == Key::CtrlC {
        return Some(Action::Interrupt);
    }
    if c.typing && c.input {
        // Typing: letters are the unit, Backspace deletes; only Enter, Esc and the arrows
        // act.
        if !matches!(key, Key::Enter | Key::Esc | Key::Up | Key::Down) {
            return None;
        }
    }
    if c.typing && matches!(key, Key::Char(ch) if ch.is_ascii_digit() || "-+.".contains(ch)) {
        return None;
    }
    KEYS.iter()
        .find(|b| b.keys.contains(&key) && b.scope.applies(c))
        .map(|b| b.action)
}

/// The rows of the key table that work in context `c` (for the help overlay).
pub fn available(c: &KeyContext) -> Vec<&'static Binding> {
    KEYS.iter().filter(|b| b.scope.applies(c)).collect()
}

/// The hint bar: the actions worth showing now, most useful first, with the hint word.
pub fn hints(c: &KeyContext) -> Vec<(&'static Binding, &'static str)> {
    let order: &[(Action, &str)] = if c.help {
        &[(Action::Help, "close help"), (Action::Quit, "quit")]
    } else if c.quitting {
        &[(Action::Quit, "quit now"), (Action::Cancel, "stay")]
    } else if c.confirming {
        &[
            (Action::Capture, "touch to confirm"),
            (Action::Rebase, "re-base"),
            (Action::Cancel, "trust it"),
            (Action::Help, "help"),
        ]
    } else if c.rebasing {
        &[
            (Action::Capture, "touch"),
            (Action::Rebase, "accept"),
            (Action::Cancel, "cancel"),
            (Action::Retake, "drop touch"),
            (Action::Select, "select"),
            (Action::Help, "help"),
        ]
    } else if c.typing && c.input {
        &[
            (Action::Capture, "record"),
            (Action::Select, "select"),
            (Action::Interrupt, "quit"),
        ]
    } else if c.check {
        &[
            (Action::Retake, "retake"),
            (Action::Keep, "keep"),
            (Action::Capture, "capture"),
            (Action::Select, "select"),
            (Action::Help, "help"),
            (Action::Quit, "quit"),
        ]
    } else if c.done {
        &[
            (Action::Write, "write"),
            (Action::Select, "go back"),
            (Action::Help, "help"),
            (Action::Quit, "quit"),
        ]
    } else {
        &[
            (Action::Capture, if c.tape { "record" } else { "capture" }),
            (Action::Retake, "retake"),
            (Action::Select, "select"),
            (Action::Skip, "skip"),
            (Action::Rebase, "re-base"),
            (Action::Write, "write"),
            (Action::Help, "help"),
            (Action::Quit, "quit"),
        ]
    };
    order
        .iter()
        .filter_map(|(a, word)| {
            let b = KEYS.iter().find(|b| b.action == *a && b.scope.applies(c))?;
            Some((b, *word))
        })
        .collect()
}

/// The guide's key table (docs/capture-guide.md holds it verbatim; a test compares).
pub fn markdown() -> String {
    let mut s = String::from("| key | what it does | in |\n|---|---|---|\n");
    for b in KEYS {
        let keys = b
            .names
            .split(", ")
            .map(|k| match k {
                "or the pedal" => k.to_string(),
                k if k.starts_with("or ") => k.to_string(),
                k => format!("`{k}`"),
            })
            .collect::<Vec<_>>()
            .join(", ");
        let scope = match b.scope {
            Scope::Both => "every session",
            Scope::Markers => "marker sessions",
            Scope::Tape => "tape sessions",
            Scope::Emulated => "the emulated arm",
        };
        s.push_str(&format!("| {keys} | {} | {scope} |\n", b.help));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_key_does_two_things_in_one_scope() {
        for (i, a) in KEYS.iter().enumerate() {
            for b in &KEYS[i + 1..] {
                let overlap = a.scope == b.scope
                    || a.scope == Scope::Both
                    || b.scope == Scope::Both
                    || (a.scope == Scope::Markers && b.scope == Scope::Emulated)
                    || (b.scope == Scope::Markers && a.scope == Scope::Emulated);
                if overlap {
                    for k in a.keys {
                        assert!(
                            !b.keys.contains(k),
                            "{k:?}: {:?} and {:?}",
                            a.action,
                            b.action
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn typing_keeps_letters_for_the_value_and_ctrl_c_always_quits() {
        let typing = KeyContext {
            tape: true,
            typing: true,
            input: true,
            ..KeyContext::default()
        };
        assert_eq!(action(Key::Char('s'), &typing), None);
        assert_eq!(action(Key::Char('q'), &typing), None);
        assert_eq!(action(Key::Enter, &typing), Some(Action::Capture));
        assert_eq!(action(Key::CtrlC, &typing), Some(Action::Interrupt));
        let empty = KeyContext {
            input: false,
            ..typing
        };
        assert_eq!(action(Key::Char('s'), &empty), Some(Action::Skip));
        assert_eq!(action(Key::Char('1'), &empty), None);
        assert_eq!(action(Key::Char('l'), &empty), None, "no re-base in tape");
        let arm = KeyContext::default();
        assert_eq!(
            action(Key::Char('D'), &arm),
            None,
            "practice keys need the emulator"
        );
        let emu = KeyContext {
            emulated: true,
            ..arm
        };
        assert_eq!(action(Key::Char('D'), &emu), Some(Action::Unplug));
    }

    #[test]
    fn every_hint_is_a_key_that_works_there() {
        for bits in 0u32..1 << 9 {
            let c = KeyContext {
                tape: bits & 1 != 0,
                emulated: bits & 2 != 0,
                typing: bits & 4 != 0,
                input: false,
                rebasing: bits & 8 != 0,
                confirming: bits & 16 != 0,
                check: bits & 32 != 0,
                done: bits & 64 != 0,
                quitting: bits & 128 != 0,
                help: bits & 256 != 0,
            };
            for (b, _) in hints(&c) {
                let works = b.keys.iter().any(|k| action(*k, &c) == Some(b.action));
                assert!(works, "{:?} hinted in {c:?} but does nothing", b.action);
            }
        }
    }
}
