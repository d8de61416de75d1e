//! The method registry: every method the harness can plan, train, tabulate and judge. It is
//! built at start-up from [`BUILT_IN`] (the paper's five methods, the release's three
//! no-language ablations and the methods added from the literature), and grows by
//! [`register`]. A method id is parsed into a [`MethodId`], a handle of a registered method,
//! at the edge (a scenario, the command line, a run file); an unknown id is one error
//! ([`UnknownMethod`]) listing the registered ids, wherever it is met.

use super::info::MethodInfo;
use super::paper;
use std::sync::{OnceLock, RwLock};

/// The methods registered at start-up, in the order tables and figures list them. A new
/// method is one line here (and its file, declared in `method/mod.rs`).
pub const BUILT_IN: &[MethodInfo] = &[
    paper::LCRL,
    paper::EXPLICIT_ORACLE,
    paper::EXPLICIT_LLM,
    paper::MASKED_ORACLE,
    paper::MASKED_LLM,
    paper::MEIRL_NO_LANG,
    paper::EXPLICITMASK_NO_LANG,
    paper::MASKEDRL_NO_LANG,
    super::bradley_terry::BRADLEY_TERRY,
];

fn registry() -> &'static RwLock<Vec<&'static MethodInfo>> {
    static REGISTRY: OnceLock<RwLock<Vec<&'static MethodInfo>>> = OnceLock::new();
    REGISTRY.get_or_init(|| RwLock::new(BUILT_IN.iter().collect()))
}

fn read() -> std::sync::RwLockReadGuard<'static, Vec<&'static MethodInfo>> {
    // A panic while registering leaves the list as it was before the push.
    registry().read().unwrap_or_else(|e| e.into_inner())
}

/// An id that is not registered: its message lists every registered id.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown method {id:?} (registered: {registered})")]
pub struct UnknownMethod {
    /// The id asked for.
    pub id: String,
    /// The registered ids, comma-separated.
    pub registered: String,
}

/// Why a method cannot be registered.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RegisterError {
    /// The id is taken.
    #[error("method {0:?} is already registered")]
    Taken(String),
    /// The id breaks the convention of new ids.
    #[error(
        "method id {0:?}: new ids are lowercase words of letters and digits joined by '-' \
         (e.g. `pairwise-bt`)"
    )]
    Spelling(String),
}

/// True when `id` follows the convention of new ids: lowercase ASCII letters and digits in
/// words joined by single hyphens (`masked-oracle`). The release's `*_no_lang` ablations keep
/// the release's spelling, so that their run ids do not change.
pub fn is_conventional(id: &str) -> bool {
    !id.is_empty()
        && id.split('-').all(|w| {
            !w.is_empty()
                && w.bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
        })
}

/// Registers `info` after the methods already registered; its handle.
pub fn register(info: MethodInfo) -> Result<MethodId, RegisterError> {
    if !is_conventional(info.id) {
        return Err(RegisterError::Spelling(info.id.to_string()));
    }
    let mut list = registry().write().unwrap_or_else(|e| e.into_inner());
    if list.iter().any(|m| m.id == info.id) {
        return Err(RegisterError::Taken(info.id.to_string()));
    }
    let info: &'static MethodInfo = Box::leak(Box::new(info));
    list.push(info);
    Ok(MethodId(info))
}

/// Every registered method, in registration order.
pub fn registered() -> Vec<MethodId> {
    read().iter().map(|m| MethodId(m)).collect()
}

/// The registered ids, in registration order.
pub fn registered_ids() -> Vec<&'static str> {
    read().iter().map(|m| m.id).collect()
}

/// A registered method: its id as run specs, tables, the claims and the gate hold it,
/// serialised as the plain id (`masked-oracle`) and parsed back through the registry, so that a
/// value of this type always names a registered method. Its facts are [`MethodId::info`]; its
/// name in figures and tables (the paper's, with its lambda or mask noise where they vary) is a
/// display label, a `String` made from it.
#[derive(Clone, Copy)]
pub struct MethodId(&'static MethodInfo);

impl MethodId {
    /// The registered method `id`.
    pub fn parse(id: &str) -> Result<MethodId, UnknownMethod> {
        read()
            .iter()
            .find(|m| m.id == id)
            .map(|m| MethodId(m))
            .ok_or_else(|| UnknownMethod {
                id: id.to_string(),
                registered: registered_ids().join(", "),
            })
    }

    /// The id as a string.
    pub fn as_str(&self) -> &'static str {
        self.0.id
    }

    /// What the harness knows of the method.
    pub fn info(&self) -> &'static MethodInfo {
        self.0
    }

    /// Its place in the registry (the order tables and figures list methods in).
    pub fn rank(&self) -> usize {
        let list = read();
        list.iter()
            .position(|m| m.id == self.0.id)
            .unwrap_or(list.len())
    }
}

impl std::ops::Deref for MethodId {
    type Target = str;
    fn deref(&self) -> &str {
        self.0.id
    }
}

impl std::fmt::Debug for MethodId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MethodId({:?})", self.0.id)
    }
}

impl std::fmt::Display for MethodId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0.id)
    }
}

impl PartialEq for MethodId {
    fn eq(&self, other: &Self) -> bool {
        self.0.id == other.0.id
    }
}

impl Eq for MethodId {}

impl PartialOrd for MethodId {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for MethodId {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.id.cmp(other.0.id)
    }
}

impl std::hash::Hash for MethodId {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.0.id.hash(state)
    }
}

impl PartialEq<&str> for MethodId {
    fn eq(&self, other: &&str) -> bool {
        self.0.id == *other
    }
}

impl PartialEq<str> for MethodId {
    fn eq(&self, other: &str) -> bool {
        self.0.id == other
    }
}

impl std::str::FromStr for MethodId {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        MethodId::parse(s)
    }
}

impl serde::Serialize for MethodId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0.id)
    }
}

impl<'de> serde::Deserialize<'de> for MethodId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let id = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        MethodId::parse(&id).map_err(serde::de::Error::custom)
    }
}
