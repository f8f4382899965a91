//! Validation of settings: every check names the field path (`emitters[0].lifetime`) and the
//! reason. The preset loader maps each path to `file:line:col`.

use glam::Vec3;
use std::fmt;

/// One problem found in a settings value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Issue {
    /// Field path from the effect's root, e.g. `emitters[0].lifetime`.
    pub path: String,
    /// Why the value is rejected, e.g. `lifetime must be > 0 (got -1)`.
    pub message: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// All problems found in a settings value (never empty when returned as an error).
#[derive(Clone, Debug, Default, PartialEq, Eq, thiserror::Error)]
pub struct ValidationErrors(pub Vec<Issue>);

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{issue}")?;
        }
        Ok(())
    }
}

/// Collects [`Issue`]s while walking a settings tree. Field names are pushed and popped so each
/// check reports its full path.
#[derive(Debug, Default)]
pub struct Validator {
    path: Vec<String>,
    issues: Vec<Issue>,
}

impl Validator {
    /// An empty validator at the root path.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether no issue has been found so far.
    #[must_use]
    pub fn is_clean(&self) -> bool {
        self.issues.is_empty()
    }

    /// Runs `f` with `field` appended to the path (`.field`).
    pub fn field(&mut self, field: &str, f: impl FnOnce(&mut Self)) {
        self.path.push(field.to_owned());
        f(self);
        self.path.pop();
    }

    /// Runs `f` for each element of a list, with `[i]` appended to the path.
    pub fn each<T>(&mut self, field: &str, items: &[T], mut f: impl FnMut(&mut Self, &T)) {
        for (i, item) in items.iter().enumerate() {
            self.path.push(format!("{field}[{i}]"));
            f(self, item);
            self.path.pop();
        }
    }

    /// The current path, joined with dots (an index segment `[i]` follows its list directly:
    /// `keys[1][0]`).
    #[must_use]
    pub fn path(&self) -> String {
        let mut out = String::new();
        for part in &self.path {
            if !out.is_empty() && !part.starts_with('[') {
                out.push('.');
            }
            out.push_str(part);
        }
        out
    }

    /// Records a problem at the current path (with `field` appended, if not empty).
    pub fn fail(&mut self, field: &str, message: impl Into<String>) {
        let mut path = self.path();
        if !field.is_empty() {
            if !path.is_empty() && !field.starts_with('[') {
                path.push('.');
            }
            path.push_str(field);
        }
        self.issues.push(Issue {
            path,
            message: message.into(),
        });
    }

    /// `value` must be finite (not NaN, not infinite). Returns whether it is.
    pub fn finite(&mut self, field: &str, value: f64) -> bool {
        if value.is_finite() {
            true
        } else {
            self.fail(field, format!("{field} must be finite (got {value})"));
            false
        }
    }

    /// Every component of `value` must be finite.
    pub fn finite_vec3(&mut self, field: &str, value: Vec3) -> bool {
        if value.is_finite() {
            true
        } else {
            self.fail(
                field,
                format!(
                    "{field} must be finite (got ({}, {}, {}))",
                    value.x, value.y, value.z
                ),
            );
            false
        }
    }

    /// `value` must be a point within the world bound ([`crate::bounds::MAX_COORDINATE`] on
    /// every axis). Returns whether it is.
    pub fn point(&mut self, field: &str, value: Vec3) -> bool {
        if !self.finite_vec3(field, value) {
            return false;
        }
        if crate::bounds::in_world(value) {
            true
        } else {
            self.fail(
                field,
                format!(
                    "{field} must lie within the world bound of {:e} m on every axis (got \
                     ({}, {}, {}))",
                    crate::bounds::MAX_COORDINATE,
                    value.x,
                    value.y,
                    value.z
                ),
            );
            false
        }
    }

    /// `value` (a length, m) must be finite, > 0 and at most the world bound
    /// ([`crate::bounds::MAX_COORDINATE`]).
    pub fn size(&mut self, field: &str, value: f64) {
        let max = f64::from(crate::bounds::MAX_COORDINATE);
        if self.finite(field, value) && !(value > 0.0 && value <= max) {
            self.fail(
                field,
                format!("{field} must lie in (0, {max:e}] m (got {value})"),
            );
        }
    }

    /// `value` must be finite and strictly positive.
    pub fn positive(&mut self, field: &str, value: f64) {
        if self.finite(field, value) && value <= 0.0 {
            self.fail(field, format!("{field} must be > 0 (got {value})"));
        }
    }

    /// `value` must be finite and not negative.
    pub fn non_negative(&mut self, field: &str, value: f64) {
        if self.finite(field, value) && value < 0.0 {
            self.fail(field, format!("{field} must be >= 0 (got {value})"));
        }
    }

    /// `value` must be finite and lie in `[lo, hi]`.
    pub fn in_range(&mut self, field: &str, value: f64, lo: f64, hi: f64) {
        if self.finite(field, value) && !(lo..=hi).contains(&value) {
            self.fail(
                field,
                format!("{field} must lie in [{lo}, {hi}] (got {value})"),
            );
        }
    }

    /// `value` must be a finite, non-zero vector (it is used as a direction).
    pub fn direction(&mut self, field: &str, value: Vec3) {
        if self.finite_vec3(field, value) && value.length_squared() < 1e-12 {
            self.fail(field, format!("{field} must be a non-zero direction"));
        }
    }

    /// Finishes: `Ok` when nothing was recorded.
    pub fn finish(self) -> Result<(), ValidationErrors> {
        if self.issues.is_empty() {
            Ok(())
        } else {
            Err(ValidationErrors(self.issues))
        }
    }
}
