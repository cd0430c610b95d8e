//! Opaque handles: each is a never-reused id into one process-wide table, so null, destroyed
//! and wrong-kind handles are detected instead of dereferenced.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, LazyLock, Mutex, MutexGuard};

use crate::context::ContextState;
use crate::models::ModelsState;
use crate::result::ResultState;
use crate::sketch::VitState;
use crate::status::{fail, LasvkStatus, Outcome};

/// What a handle names.
#[derive(Clone)]
pub(crate) enum Object {
    Context(Arc<ContextState>),
    Models(Arc<ModelsState>),
    Result(Arc<ResultState>),
    Vit(Arc<VitState>),
}

impl Object {
    fn kind(&self) -> &'static str {
        match self {
            Object::Context(_) => "context",
            Object::Models(_) => "models",
            Object::Result(_) => "result",
            Object::Vit(_) => "vit",
        }
    }
}

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

fn table() -> MutexGuard<'static, HashMap<u64, Object>> {
    static TABLE: LazyLock<Mutex<HashMap<u64, Object>>> = LazyLock::new(Mutex::default);
    // The table only maps ids to Arcs; a panic elsewhere cannot leave it half-updated.
    TABLE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Registers `object` and returns its handle value (never 0, never reused).
pub(crate) fn insert(object: Object) -> u64 {
    let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
    table().insert(id, object);
    id
}

/// The object behind a handle.
pub(crate) fn get(id: u64, expected: &'static str) -> Outcome<Object> {
    if id == 0 {
        return fail(LasvkStatus::LasvkErrorInvalidHandle, format!("the {expected} handle is null"));
    }
    match table().get(&id) {
        Some(o) if o.kind() == expected => Ok(o.clone()),
        Some(o) => {
            fail(LasvkStatus::LasvkErrorInvalidHandle, format!("handle {id:#x} is a {}, not a {expected}", o.kind()))
        }
        None => fail(
            LasvkStatus::LasvkErrorInvalidHandle,
            format!("{expected} handle {id:#x} is not live (destroyed, or never created)"),
        ),
    }
}

/// Removes a handle if `may_remove` accepts its object (checked under the table lock, so
/// no other call can pick the object up in between).
pub(crate) fn remove(id: u64, expected: &'static str, may_remove: impl FnOnce(&Object) -> Outcome) -> Outcome<Object> {
    get(id, expected)?;
    let mut t = table();
    let object = t.get(&id).ok_or_else(|| {
        crate::status::Failure(LasvkStatus::LasvkErrorInvalidHandle, format!("{expected} handle {id:#x} is not live"))
    })?;
    may_remove(object)?;
    Ok(t.remove(&id).expect("present under the same lock"))
}
