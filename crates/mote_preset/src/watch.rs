//! Hot reload from files: [`PresetWatcher`] watches one preset file and applies each saved edit
//! to the running effect, keeping its particles.
//!
//! The watcher listens through the `notify` crate (inotify, FSEvents, ReadDirectoryChangesW) on
//! the file's folder, so that editors which save by writing a new file and renaming it over the
//! old one are seen too. [`PresetWatcher::poll`] never blocks: a game calls it once a frame.
//! A change is acted on once the file has been quiet for [`SETTLE`] (a save is often a
//! truncation then a write, and reading between them would see half a file), and only when the
//! file's text differs from the text last loaded (an editor's several events for one save give
//! one reload).
//!
//! [`PresetWatcher::apply`] hands the new settings to
//! [`reload_effect`](mote_engine::reload_effect), which checks them against the world's budget
//! and the effect's live particles and networks, and replaces the [`Effect`](mote_engine::Effect)'s
//! settings; the emit stage recompiles every stage's part at the next step. What a reload
//! replaces and keeps: the particles stay as they are; each emitter keeps its state (clock,
//! random stream, accumulator) and, field by field, what the game changed at run time unless
//! the edit changed that field ([`EmitterSettings::reload`](mote_engine::EmitterSettings::reload));
//! structures are not rebuilt. A text that does not parse or validate leaves the old effect
//! running and is returned as the error, with `file:line:col` of each problem.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use bevy_ecs::world::World;
use mote_engine::EffectId;
use notify::{RecursiveMode, Watcher};

use crate::{Diagnostic, LineCol, PresetError, locate, parse_preset};

/// How long the file must be quiet after an event before it is read (50 ms).
pub const SETTLE: Duration = Duration::from_millis(50);

/// Watches one preset file for saved edits.
pub struct PresetWatcher {
    path: PathBuf,
    file: String,
    events: Receiver<notify::Result<notify::Event>>,
    _watcher: notify::RecommendedWatcher,
    /// The text last loaded (or last found broken).
    last: Option<String>,
    /// When the last event concerning the file arrived, if it has not been read since.
    pending: Option<Instant>,
}

impl std::fmt::Debug for PresetWatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PresetWatcher")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl PresetWatcher {
    /// Starts watching `path`. Its current text counts as loaded: only later edits are
    /// reported.
    pub fn new(path: impl AsRef<Path>) -> Result<Self, PresetError> {
        let path = path.as_ref().to_path_buf();
        let file = path.display().to_string();
        let io = |source: std::io::Error| PresetError::Io {
            file: file.clone(),
            source,
        };
        let text = std::fs::read_to_string(&path).map_err(io)?;
        let (tx, events) = channel();
        let mut watcher = notify::recommended_watcher(tx)
            .map_err(|e| io(std::io::Error::other(e.to_string())))?;
        let folder = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        watcher
            .watch(&folder, RecursiveMode::NonRecursive)
            .map_err(|e| io(std::io::Error::other(e.to_string())))?;
        Ok(Self {
            path,
            file,
            events,
            _watcher: watcher,
            last: Some(text),
            pending: None,
        })
    }

    /// The watched file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Drains the file events without blocking. When the file, quiet for [`SETTLE`] since its
    /// last event, holds a text other than the one last loaded: `Some(Ok(settings))` for a
    /// valid preset, `Some(Err(..))` with each problem's `file:line:col` otherwise; `None`
    /// when nothing changed (or the file is still settling).
    pub fn poll(&mut self) -> Option<Result<mote_engine::EffectSettings, PresetError>> {
        let name = self.path.file_name()?.to_owned();
        while let Ok(event) = self.events.try_recv() {
            let touched = match event {
                Ok(e) => e.paths.iter().any(|p| p.file_name() == Some(&name)),
                // A lost event: look at the file anyway.
                Err(_) => true,
            };
            if touched {
                self.pending = Some(Instant::now());
            }
        }
        let since = self.pending?;
        if since.elapsed() < SETTLE {
            return None;
        }
        self.pending = None;
        self.reread()
    }

    /// Reads the file now, as [`poll`](Self::poll) does after an event.
    pub fn reread(&mut self) -> Option<Result<mote_engine::EffectSettings, PresetError>> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            // Between an editor's delete and rename the file may be briefly absent: the rename's
            // own event follows.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            Err(source) => {
                return Some(Err(PresetError::Io {
                    file: self.file.clone(),
                    source,
                }));
            }
        };
        if self.last.as_deref() == Some(text.as_str()) {
            return None;
        }
        let parsed = parse_preset(&text, &self.file);
        self.last = Some(text);
        Some(parsed)
    }

    /// [`poll`](Self::poll), then a valid edit replaces the settings of the live effect
    /// `effect` in `world` ([`reload_effect`](mote_engine::reload_effect)). `Some(Ok(()))`:
    /// reloaded (the stages recompile at the next step); `Some(Err(..))`: the old effect keeps
    /// running, and the error says where and why; `None`: no change.
    pub fn apply(
        &mut self,
        world: &mut World,
        effect: EffectId,
    ) -> Option<Result<(), PresetError>> {
        self.apply_settings(world, effect).map(|r| r.map(|_| ()))
    }

    /// [`apply`](Self::apply), returning the settings now running when the reload took.
    pub fn apply_settings(
        &mut self,
        world: &mut World,
        effect: EffectId,
    ) -> Option<Result<mote_engine::EffectSettings, PresetError>> {
        let settings = match self.poll()? {
            Ok(s) => s,
            Err(e) => return Some(Err(e)),
        };
        Some(
            mote_engine::reload_effect(world, effect, settings.clone())
                .map(|()| settings)
                .map_err(|errors| {
                    let text = self.last.clone().unwrap_or_default();
                    PresetError::Invalid(
                        errors
                            .0
                            .into_iter()
                            .map(|issue| Diagnostic {
                                file: self.file.clone(),
                                at: locate(&text, &issue.path)
                                    .unwrap_or(LineCol { line: 1, col: 1 }),
                                path: issue.path,
                                message: issue.message,
                            })
                            .collect(),
                    )
                }),
        )
    }
}
