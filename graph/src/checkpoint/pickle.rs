//! A pickle virtual machine for the subset of protocols 2-5 that `torch.save` and PyTorch
//! Lightning produce. It builds a plain value tree and never executes anything: globals stay
//! names, `REDUCE` / `NEWOBJ` / `BUILD` stay records for the caller to interpret.
//!
//! Hand-written (not a pickle crate) because it must never run code. Hostile pickles are
//! bounded three ways: values are shared through `Rc`, so `DUP` / memo `GET` cost O(1) and
//! never copy a tree; nesting is limited to [`MAX_DEPTH`], so neither the VM nor the recursive
//! readers (and `Drop`) can overflow the stack; and a list or dict can no longer be modified
//! once it sits inside another container, which rules out cycles (Python's pickler finishes
//! every container before it stores it elsewhere, so real checkpoints never do that).

use std::cell::{Cell, Ref, RefCell};
use std::collections::BTreeMap;
use std::rc::Rc;

use super::CheckpointError as E;

/// Deepest nesting of containers accepted (torch checkpoints nest fewer than 20 levels).
pub const MAX_DEPTH: u32 = 200;

/// A decoded pickle value; containers are shared, as pickle's memo shares them.
#[derive(Clone, Debug)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(Rc<str>),
    Bytes(Rc<[u8]>),
    Tuple(Rc<Fixed>),
    List(Rc<Mutable<Value>>),
    Dict(Rc<Mutable<(Value, Value)>>),
    /// `module.name`, unresolved.
    Global(Rc<str>, Rc<str>),
    /// `callable(*args)`, unevaluated (REDUCE, NEWOBJ), with the items SETITEMS added to it
    /// afterwards (OrderedDict and dict subclasses are pickled that way).
    Call(Rc<Call>),
    /// `obj.__setstate__(state)` (BUILD): items `[obj, state]`.
    Build(Rc<Fixed>),
    /// A persistent id (torch: a storage reference): items `[id]`.
    PersId(Rc<Fixed>),
}

/// An immutable container (tuple, BUILD, persistent id) with its nesting depth.
#[derive(Debug)]
pub struct Fixed {
    pub items: Vec<Value>,
    depth: u32,
}

/// A list or dict: filled while it is being built, frozen once stored in another container.
#[derive(Debug)]
pub struct Mutable<T> {
    items: RefCell<Vec<T>>,
    depth: Cell<u32>,
    frozen: Cell<bool>,
}

impl<T> Default for Mutable<T> {
    fn default() -> Self {
        Mutable { items: RefCell::new(Vec::new()), depth: Cell::new(1), frozen: Cell::new(false) }
    }
}

impl<T> Mutable<T> {
    pub fn items(&self) -> Ref<'_, Vec<T>> {
        self.items.borrow()
    }
}

/// A REDUCE / NEWOBJ record.
#[derive(Debug)]
pub struct Call {
    pub func: Value,
    pub args: Value,
    /// Items added by SETITEM(S).
    pub items: Mutable<(Value, Value)>,
    depth: u32,
}

impl Value {
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(v) => Some(*v),
            Value::Bool(b) => Some(i64::from(*b)),
            _ => None,
        }
    }

    /// Items of a tuple.
    pub fn as_tuple(&self) -> Option<&[Value]> {
        match self {
            Value::Tuple(t) => Some(&t.items),
            _ => None,
        }
    }

    /// Containers nested in this value, itself included (0 for a scalar).
    pub fn depth(&self) -> u32 {
        match self {
            Value::Tuple(f) | Value::Build(f) | Value::PersId(f) => f.depth,
            Value::List(l) => l.depth.get(),
            Value::Dict(d) => d.depth.get(),
            Value::Call(c) => c.depth.max(c.items.depth.get()),
            _ => 0,
        }
    }

    /// Items of a dict, also through the usual wrappers (OrderedDict(...), a dict subclass
    /// rebuilt by NEWOBJ + SETITEMS, BUILD with a dict state).
    pub fn dict_items(&self) -> Option<Vec<(Value, Value)>> {
        match self {
            Value::Dict(d) => Some(d.items().clone()),
            Value::Build(b) => b.items[0].dict_items().or_else(|| b.items[1].dict_items()),
            Value::Call(c) => {
                let items = c.items.items();
                if !items.is_empty() {
                    return Some(items.clone());
                }
                match c.args.as_tuple() {
                    Some([a]) => a.dict_items(),
                    Some([]) => Some(Vec::new()),
                    _ => None,
                }
            }
            _ => None,
        }
    }

    /// The value under string key `key` of a dict-like value.
    pub fn get(&self, key: &str) -> Option<Value> {
        self.dict_items()?.into_iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v)
    }

    /// Marks a list or dict as stored inside another container: no more changes.
    fn freeze(&self) {
        match self {
            Value::List(l) => l.frozen.set(true),
            Value::Dict(d) => d.frozen.set(true),
            Value::Call(c) => c.items.frozen.set(true),
            _ => {}
        }
    }
}

/// The depth of a new container holding `children`, or an error past [`MAX_DEPTH`].
fn depth_of<'a>(children: impl IntoIterator<Item = &'a Value>) -> Result<u32, E> {
    let d = 1 + children.into_iter().map(Value::depth).max().unwrap_or(0);
    if d > MAX_DEPTH {
        return Err(E::Format(format!("pickle nests containers deeper than {MAX_DEPTH} levels")));
    }
    Ok(d)
}

fn fixed(items: Vec<Value>) -> Result<Rc<Fixed>, E> {
    items.iter().for_each(Value::freeze);
    Ok(Rc::new(Fixed { depth: depth_of(&items)?, items }))
}

/// Adds `new` to a list or dict being built; `children` are the values among them.
fn extend<T>(target: &Mutable<T>, new: Vec<T>, children: &[&Value]) -> Result<(), E> {
    children.iter().for_each(|c| c.freeze());
    if target.frozen.get() {
        return Err(E::Format(
            "pickle modifies a container already stored in another one (cyclic structures are not supported)".into(),
        ));
    }
    let d = depth_of(children.iter().copied())?.max(target.depth.get());
    target.depth.set(d);
    target.items.borrow_mut().extend(new);
    Ok(())
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: BTreeMap<u32, Value>,
}

impl Machine<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], E> {
        let end = self.pos.checked_add(n).ok_or(E::Truncated("pickle"))?;
        let s = self.data.get(self.pos..end).ok_or(E::Truncated("pickle"))?;
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, E> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, E> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, E> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], E> {
        let mut a = [0; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    /// A length field, which must fit in the rest of the pickle.
    fn len64(&mut self) -> Result<usize, E> {
        usize::try_from(self.u64()?).map_err(|_| E::Truncated("pickle"))
    }

    fn line(&mut self) -> Result<String, E> {
        let rest = &self.data[self.pos..];
        let n = rest.iter().position(|&b| b == b'\n').ok_or(E::Truncated("pickle text line"))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }

    fn pop(&mut self) -> Result<Value, E> {
        self.stack.pop().ok_or_else(|| E::Format("pickle stack underflow".into()))
    }

    fn pop_mark(&mut self) -> Result<Vec<Value>, E> {
        let m = self.marks.pop().ok_or_else(|| E::Format("pickle MARK missing".into()))?;
        if m > self.stack.len() {
            return Err(E::Format("pickle MARK beyond the stack".into()));
        }
        Ok(self.stack.split_off(m))
    }

    fn top(&self) -> Result<&Value, E> {
        self.stack.last().ok_or_else(|| E::Format("pickle stack underflow".into()))
    }

    fn utf8(&mut self, n: usize) -> Result<Value, E> {
        let b = self.take(n)?;
        Ok(Value::Str(String::from_utf8_lossy(b).into()))
    }

    fn memo_put(&mut self, i: u32) -> Result<(), E> {
        let v = self.top()?.clone();
        self.memo.insert(i, v);
        Ok(())
    }
}

/// Adds `items` (key, value, key, value, ...) to the dict-like value `target`.
fn set_items(target: &Value, items: Vec<Value>) -> Result<(), E> {
    let dict = match target {
        Value::Dict(d) => &**d,
        // An OrderedDict or dict subclass created by REDUCE / NEWOBJ.
        Value::Call(c) => &c.items,
        _ => return Err(E::Format("pickle SETITEM(S) on a non-dict".into())),
    };
    let children: Vec<&Value> = items.iter().collect();
    let pairs = items.chunks_exact(2).map(|c| (c[0].clone(), c[1].clone())).collect();
    extend(dict, pairs, &children)
}

fn append(target: &Value, items: Vec<Value>) -> Result<(), E> {
    match target {
        Value::List(l) => {
            let children: Vec<&Value> = items.iter().collect();
            extend(l, items.clone(), &children)
        }
        _ => Err(E::Format("pickle APPEND(S) on a non-list".into())),
    }
}

fn list(items: Vec<Value>) -> Result<Value, E> {
    let l = Rc::new(Mutable::default());
    append(&Value::List(l.clone()), items)?;
    Ok(Value::List(l))
}

fn call(func: Value, args: Value) -> Result<Value, E> {
    func.freeze();
    args.freeze();
    let depth = depth_of([&func, &args])?;
    Ok(Value::Call(Rc::new(Call { func, args, items: Mutable::default(), depth })))
}

/// Decodes one pickle.
pub fn load(data: &[u8]) -> Result<Value, E> {
    let mut m = Machine { data, pos: 0, stack: Vec::new(), marks: Vec::new(), memo: BTreeMap::new() };
    loop {
        let op = m.u8()?;
        match op {
            0x80 => {
                m.u8()?; // PROTO
            }
            0x95 => {
                m.u64()?; // FRAME
            }
            b'.' => return m.pop(),
            b'(' => m.marks.push(m.stack.len()),
            b'}' => m.stack.push(Value::Dict(Rc::default())),
            b']' => m.stack.push(Value::List(Rc::default())),
            b')' => m.stack.push(Value::Tuple(fixed(Vec::new())?)),
            b't' => {
                let items = m.pop_mark()?;
                m.stack.push(Value::Tuple(fixed(items)?));
            }
            0x85..=0x87 => {
                let n = usize::from(op - 0x84);
                if m.stack.len() < n {
                    return Err(E::Format("pickle TUPLEn underflow".into()));
                }
                let items = m.stack.split_off(m.stack.len() - n);
                m.stack.push(Value::Tuple(fixed(items)?));
            }
            b'l' | 0x91 => {
                // LIST, FROZENSET (kept as a list)
                let items = m.pop_mark()?;
                m.stack.push(list(items)?);
            }
            b'd' => {
                let items = m.pop_mark()?;
                let d = Value::Dict(Rc::default());
                set_items(&d, items)?;
                m.stack.push(d);
            }
            b's' => {
                let v = m.pop()?;
                let k = m.pop()?;
                set_items(m.top()?, vec![k, v])?;
            }
            b'u' => {
                let items = m.pop_mark()?;
                set_items(m.top()?, items)?;
            }
            b'a' => {
                let v = m.pop()?;
                append(m.top()?, vec![v])?;
            }
            b'e' | 0x90 => {
                // APPENDS, ADDITEMS
                let items = m.pop_mark()?;
                append(m.top()?, items)?;
            }
            0x8f => m.stack.push(Value::List(Rc::default())), // EMPTY_SET (kept as a list)
            b'q' => {
                let i = u32::from(m.u8()?);
                m.memo_put(i)?;
            }
            b'r' => {
                let i = m.u32()?;
                m.memo_put(i)?;
            }
            0x94 => {
                let i = u32::try_from(m.memo.len()).map_err(|_| E::Format("pickle memo too large".into()))?;
                m.memo_put(i)?;
            }
            b'p' => {
                let i: u32 = m.line()?.trim().parse().map_err(|_| E::Format("pickle PUT index".into()))?;
                m.memo_put(i)?;
            }
            b'h' | b'j' | b'g' => {
                let i = match op {
                    b'h' => u32::from(m.u8()?),
                    b'j' => m.u32()?,
                    _ => m.line()?.trim().parse().map_err(|_| E::Format("pickle GET index".into()))?,
                };
                let v = m.memo.get(&i).cloned().ok_or_else(|| E::Format(format!("pickle memo {i} missing")))?;
                m.stack.push(v);
            }
            b'J' => {
                let v = i32::from_le_bytes(m.array()?);
                m.stack.push(Value::Int(i64::from(v)));
            }
            b'K' => {
                let v = m.u8()?;
                m.stack.push(Value::Int(i64::from(v)));
            }
            b'M' => {
                let v = u16::from_le_bytes(m.array()?);
                m.stack.push(Value::Int(i64::from(v)));
            }
            0x8a | 0x8b => {
                let n = if op == 0x8a { usize::from(m.u8()?) } else { m.u32()? as usize };
                let b = m.take(n)?;
                if n > 8 {
                    return Err(E::Format("pickle integer wider than 64 bits".into()));
                }
                let mut v: i64 = 0;
                for (i, &byte) in b.iter().enumerate() {
                    v |= i64::from(byte) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                m.stack.push(Value::Int(v));
            }
            b'I' | b'L' => {
                let s = m.line()?;
                let s = s.trim().trim_end_matches('L');
                let v = match s {
                    "00" => Value::Bool(false),
                    "01" => Value::Bool(true),
                    _ => Value::Int(s.parse().map_err(|_| E::Format(format!("pickle INT `{s}`")))?),
                };
                m.stack.push(v);
            }
            b'G' => {
                let v = f64::from_be_bytes(m.array()?);
                m.stack.push(Value::Float(v));
            }
            b'F' => {
                let s = m.line()?;
                m.stack.push(Value::Float(s.trim().parse().map_err(|_| E::Format("pickle FLOAT".into()))?));
            }
            0x8c | b'U' => {
                let n = usize::from(m.u8()?);
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            b'X' | b'T' => {
                let n = m.u32()? as usize;
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            0x8d => {
                let n = m.len64()?;
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            b'C' | b'B' | 0x8e => {
                let n = match op {
                    b'C' => usize::from(m.u8()?),
                    b'B' => m.u32()? as usize,
                    _ => m.len64()?,
                };
                let b: Rc<[u8]> = m.take(n)?.into();
                m.stack.push(Value::Bytes(b));
            }
            b'N' => m.stack.push(Value::None),
            0x88 => m.stack.push(Value::Bool(true)),
            0x89 => m.stack.push(Value::Bool(false)),
            b'c' => {
                let module = m.line()?;
                let name = m.line()?;
                m.stack.push(Value::Global(module.into(), name.into()));
            }
            0x93 => {
                let name = m.pop()?;
                let module = m.pop()?;
                match (module, name) {
                    (Value::Str(module), Value::Str(name)) => m.stack.push(Value::Global(module, name)),
                    _ => return Err(E::Format("pickle STACK_GLOBAL of non-strings".into())),
                }
            }
            b'R' | 0x81 => {
                let args = m.pop()?;
                let func = m.pop()?;
                m.stack.push(call(func, args)?);
            }
            0x92 => {
                let _kwargs = m.pop()?;
                let args = m.pop()?;
                let cls = m.pop()?;
                m.stack.push(call(cls, args)?);
            }
            b'b' => {
                let state = m.pop()?;
                let obj = m.pop()?;
                m.stack.push(Value::Build(fixed(vec![obj, state])?));
            }
            b'Q' => {
                let pid = m.pop()?;
                m.stack.push(Value::PersId(fixed(vec![pid])?));
            }
            b'P' => {
                let s = m.line()?;
                m.stack.push(Value::PersId(fixed(vec![Value::Str(s.into())])?));
            }
            b'0' => {
                m.pop()?;
            }
            b'1' => {
                m.pop_mark()?;
            }
            b'2' => {
                let v = m.top()?.clone();
                m.stack.push(v);
            }
            other => {
                return Err(E::Format(format!("unsupported pickle opcode 0x{other:02x} at byte {}", m.pos - 1)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(data: &[u8]) -> String {
        load(data).expect_err("must fail").to_string()
    }

    #[test]
    fn deep_nesting_is_refused_without_overflowing_the_stack() {
        // 100,000 nested 1-tuples: `K 0`, then TUPLE1 100,000 times.
        let mut p = vec![0x80, 2, b'K', 0];
        p.extend(std::iter::repeat_n(0x85, 100_000));
        p.push(b'.');
        assert!(err(&p).contains("deeper than 200 levels"));
        // The same through lists (each APPENDed into the one below) and MARK ... TUPLE.
        let mut p = vec![0x80, 2];
        p.extend(std::iter::repeat_n(b']', 100_000));
        p.extend(std::iter::repeat_n(b'a', 99_999));
        p.push(b'.');
        assert!(err(&p).contains("deeper than"));
        let mut p = vec![0x80, 2];
        p.extend(std::iter::repeat_n(b'(', 100_000));
        p.extend(std::iter::repeat_n(b't', 100_000));
        p.push(b'.');
        assert!(err(&p).contains("deeper than"));
        // Just under the limit works.
        let mut p = vec![b'K', 7];
        p.extend(std::iter::repeat_n(0x85, MAX_DEPTH as usize));
        p.push(b'.');
        assert_eq!(load(&p).unwrap().depth(), MAX_DEPTH);
    }

    #[test]
    fn shared_values_are_not_copied() {
        // DUP + TUPLE2 40 times: 2^40 leaves if copied, 40 small nodes when shared.
        let mut p = vec![0x80, 2, b'K', 1];
        for _ in 0..40 {
            p.extend([b'2', 0x86]);
        }
        p.push(b'.');
        let v = load(&p).unwrap();
        assert_eq!(v.depth(), 40);
        let Value::Tuple(t) = &v else { panic!("a tuple") };
        assert!(Rc::ptr_eq(
            match &t.items[0] {
                Value::Tuple(a) => a,
                _ => panic!(),
            },
            match &t.items[1] {
                Value::Tuple(b) => b,
                _ => panic!(),
            }
        ));
    }

    #[test]
    fn cycles_are_refused() {
        // l = []; l.append(l)
        assert!(err(b"]q\x00h\x00a.").contains("already stored"));
        // d = {}; d['k'] = (d,)
        assert!(err(b"}q\x00X\x01\x00\x00\x00kh\x00\x85s.").contains("already stored"));
    }

    #[test]
    fn lengths_past_the_end_are_truncation() {
        let mut p = vec![0x8d];
        p.extend(u64::MAX.to_le_bytes());
        assert!(err(&p).contains("truncated"));
        let mut p = vec![0x8e];
        p.extend((u64::MAX / 2).to_le_bytes());
        assert!(err(&p).contains("truncated"));
        assert!(err(b"X\xff\xff\xff\xffab").contains("truncated"));
    }
}
