//! What an episode holds: named keys, each with a role, an element type and a per-step shape.
//!
//! The schema is stored in the root `.zattrs` of every store (under `"olx"`), so a store says by
//! itself which of its `data/<key>` arrays are observations, conditioning labels or actions.

use serde::{Deserialize, Serialize};

use super::error::{DatasetError, Result};

/// The role of a key in an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeyKind {
    /// A low-dimensional observation (`f32`, e.g. proprioception `(D,)`).
    LowDim,
    /// A camera image (`u8`, `(H, W, 3)`, row-major, RGB).
    Image,
    /// A per-step conditioning label the policy also sees (`f32`, e.g. Kitchen's 28-D one-hot).
    Condition,
    /// The action (`f32`, `(Da,)`). A schema has exactly one.
    Action,
}

/// The element type of a key; it follows from the [`KeyKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DType {
    /// 32-bit float, little endian (Zarr `<f4`).
    F32,
    /// Unsigned byte (Zarr `|u1`).
    U8,
}

impl DType {
    /// The Zarr v2 dtype string (`<f4` or `|u1`).
    pub fn zarr_v2(self) -> &'static str {
        match self {
            DType::F32 => "<f4",
            DType::U8 => "|u1",
        }
    }

    /// The Rust name of the element type (`f32`, `u8`), used in error messages.
    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "f32",
            DType::U8 => "u8",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 => 4,
            DType::U8 => 1,
        }
    }
}

impl KeyKind {
    /// The element type every key of this kind has.
    pub fn dtype(self) -> DType {
        match self {
            KeyKind::Image => DType::U8,
            KeyKind::LowDim | KeyKind::Condition | KeyKind::Action => DType::F32,
        }
    }

    /// Whether the policy sees this key as an observation (low-dim and image keys).
    pub fn is_obs(self) -> bool {
        matches!(self, KeyKind::LowDim | KeyKind::Image)
    }
}

/// One key of a schema: its name, role and per-step shape (the shape of one step, without the
/// time axis).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeySpec {
    /// The key; the store array is `data/<name>`.
    pub name: String,
    /// Its role.
    pub kind: KeyKind,
    /// Per-step shape: `(D,)` for vectors, `(H, W, 3)` for images.
    pub shape: Vec<usize>,
}

impl KeySpec {
    /// The element type (from the kind).
    pub fn dtype(&self) -> DType {
        self.kind.dtype()
    }

    /// Elements per step (product of the per-step shape).
    pub fn step_len(&self) -> usize {
        self.shape.iter().product()
    }
}

/// The keys of every episode in a store or buffer, sorted by name.
///
/// Built with [`Schema::builder`]; exactly one [`KeyKind::Action`] key, images `(H, W, 3)`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Schema {
    keys: Vec<KeySpec>,
}

impl Schema {
    /// Starts an empty schema.
    pub fn builder() -> SchemaBuilder {
        SchemaBuilder { keys: Vec::new() }
    }

    /// Validates and sorts a list of key specs.
    ///
    /// # Errors
    /// [`DatasetError::DuplicateKey`], [`DatasetError::InvalidKeyName`],
    /// [`DatasetError::InvalidShape`] (empty shape, a zero dimension, an image not `(H, W, 3)`),
    /// [`DatasetError::ActionKeyCount`] unless exactly one action key is declared.
    pub fn new(mut keys: Vec<KeySpec>) -> Result<Self> {
        keys.sort_by(|a, b| a.name.cmp(&b.name));
        for pair in keys.windows(2) {
            if pair[0].name == pair[1].name {
                return Err(DatasetError::DuplicateKey {
                    key: pair[0].name.clone(),
                });
            }
        }
        for k in &keys {
            validate_name(&k.name)?;
            let bad = |reason| DatasetError::InvalidShape {
                key: k.name.clone(),
                shape: k.shape.clone(),
                reason,
            };
            if k.shape.is_empty() {
                return Err(bad("per-step shape must have at least one dimension"));
            }
            if k.shape.contains(&0) {
                return Err(bad("dimensions must be positive"));
            }
            if k.kind == KeyKind::Image && (k.shape.len() != 3 || k.shape[2] != 3) {
                return Err(bad("images must be (H, W, 3)"));
            }
        }
        let n_action = keys.iter().filter(|k| k.kind == KeyKind::Action).count();
        if n_action != 1 {
            return Err(DatasetError::ActionKeyCount { found: n_action });
        }
        Ok(Self { keys })
    }

    /// All keys, sorted by name.
    pub fn keys(&self) -> &[KeySpec] {
        &self.keys
    }

    /// The spec of `name`, if declared.
    pub fn get(&self, name: &str) -> Option<&KeySpec> {
        self.keys
            .binary_search_by(|k| k.name.as_str().cmp(name))
            .ok()
            .map(|i| &self.keys[i])
    }

    /// The spec of `name`.
    ///
    /// # Errors
    /// [`DatasetError::UnknownKey`] if the schema does not declare it.
    pub fn require(&self, name: &str) -> Result<&KeySpec> {
        self.get(name).ok_or_else(|| DatasetError::UnknownKey {
            key: name.to_string(),
            known: self.names(),
        })
    }

    /// The key names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.keys.iter().map(|k| k.name.clone()).collect()
    }

    /// The action key.
    pub fn action(&self) -> &KeySpec {
        // `Schema::new` guarantees exactly one action key.
        self.keys
            .iter()
            .find(|k| k.kind == KeyKind::Action)
            .unwrap_or(&self.keys[0])
    }

    /// The action dimension `Da` (elements per step of the action key).
    pub fn action_dim(&self) -> usize {
        self.action().step_len()
    }

    /// Keys of the given kind, sorted by name.
    pub fn of_kind(&self, kind: KeyKind) -> impl Iterator<Item = &KeySpec> {
        self.keys.iter().filter(move |k| k.kind == kind)
    }
}

fn validate_name(name: &str) -> Result<()> {
    let bad = |reason| DatasetError::InvalidKeyName {
        key: name.to_string(),
        reason,
    };
    if name.is_empty() {
        return Err(bad("empty"));
    }
    if name.starts_with('.') {
        return Err(bad("starts with '.'"));
    }
    if name.contains(['/', '\\']) {
        return Err(bad("contains a path separator"));
    }
    if name.chars().any(|c| c.is_control()) {
        return Err(bad("contains a control character"));
    }
    Ok(())
}

/// Builder of a [`Schema`]: one call per key, then [`SchemaBuilder::build`].
#[derive(Debug, Clone)]
pub struct SchemaBuilder {
    keys: Vec<KeySpec>,
}

impl SchemaBuilder {
    /// Adds a low-dimensional `f32` observation of `dim` elements per step.
    pub fn low_dim(self, name: &str, dim: usize) -> Self {
        self.key(name, KeyKind::LowDim, vec![dim])
    }

    /// Adds an RGB `u8` camera image of `height × width × 3` per step.
    pub fn image(self, name: &str, height: usize, width: usize) -> Self {
        self.key(name, KeyKind::Image, vec![height, width, 3])
    }

    /// Adds a per-step `f32` conditioning label of `dim` elements (e.g. a one-hot).
    pub fn condition(self, name: &str, dim: usize) -> Self {
        self.key(name, KeyKind::Condition, vec![dim])
    }

    /// Adds the `f32` action of `dim` elements per step.
    pub fn action(self, name: &str, dim: usize) -> Self {
        self.key(name, KeyKind::Action, vec![dim])
    }

    /// Adds a key with an arbitrary per-step shape (e.g. keypoints `(9, 2)`).
    pub fn key(mut self, name: &str, kind: KeyKind, shape: Vec<usize>) -> Self {
        self.keys.push(KeySpec {
            name: name.to_string(),
            kind,
            shape,
        });
        self
    }

    /// Validates the keys; see [`Schema::new`] for the errors.
    ///
    /// # Errors
    /// As [`Schema::new`].
    pub fn build(self) -> Result<Schema> {
        Schema::new(self.keys)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_sorts_and_finds_keys() {
        let s = Schema::builder()
            .low_dim("state", 3)
            .action("action", 2)
            .image("cam", 4, 5)
            .build()
            .unwrap();
        assert_eq!(s.names(), vec!["action", "cam", "state"]);
        assert_eq!(s.get("cam").unwrap().shape, vec![4, 5, 3]);
        assert_eq!(s.action().name, "action");
        assert_eq!(s.action_dim(), 2);
        assert!(s.get("nope").is_none());
    }

    #[test]
    fn schema_rejects_bad_declarations() {
        let two_actions = Schema::builder().action("a", 1).action("b", 1).build();
        assert!(matches!(
            two_actions,
            Err(DatasetError::ActionKeyCount { found: 2 })
        ));
        let dup = Schema::builder().action("a", 1).low_dim("a", 2).build();
        assert!(matches!(dup, Err(DatasetError::DuplicateKey { .. })));
        let img = Schema::builder()
            .action("a", 1)
            .key("img", KeyKind::Image, vec![4, 4, 1])
            .build();
        assert!(matches!(img, Err(DatasetError::InvalidShape { .. })));
        let name = Schema::builder().action("a/b", 1).build();
        assert!(matches!(name, Err(DatasetError::InvalidKeyName { .. })));
    }
}
