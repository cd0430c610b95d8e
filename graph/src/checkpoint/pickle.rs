//! A pickle virtual machine for the subset of protocols 2-5 that `torch.save` and PyTorch
//! Lightning produce. It builds a plain value tree and never executes anything: globals stay
//! names, `REDUCE` / `NEWOBJ` / `BUILD` stay records for the caller to interpret.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use super::CheckpointError as E;

/// A decoded pickle value. Lists and dicts are shared (`Rc`), as pickle's memo shares them.
#[derive(Clone, Debug)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Value>),
    List(Rc<RefCell<Vec<Value>>>),
    Dict(Rc<RefCell<Vec<(Value, Value)>>>),
    /// `module.name`, unresolved.
    Global(String, String),
    /// `callable(*args)`, unevaluated (REDUCE, NEWOBJ), with the items SETITEMS added to it
    /// afterwards (OrderedDict and dict subclasses are pickled that way); shared like a dict.
    Call(Box<Value>, Box<Value>, Rc<RefCell<Vec<(Value, Value)>>>),
    /// `obj.__setstate__(state)` (BUILD).
    Build(Box<Value>, Box<Value>),
    /// A persistent id (torch: a storage reference).
    PersId(Box<Value>),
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

    /// Items of a dict, also through the usual wrappers (OrderedDict(...), a dict subclass
    /// rebuilt by NEWOBJ + SETITEMS, BUILD with a dict state).
    pub fn dict_items(&self) -> Option<Vec<(Value, Value)>> {
        match self {
            Value::Dict(d) => Some(d.borrow().clone()),
            Value::Build(obj, state) => obj.dict_items().or_else(|| state.dict_items()),
            Value::Call(_, args, items) => {
                let items = items.borrow();
                if !items.is_empty() {
                    return Some(items.clone());
                }
                match args.as_ref() {
                    Value::Tuple(a) if a.len() == 1 => a[0].dict_items(),
                    Value::Tuple(a) if a.is_empty() => Some(Vec::new()),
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
        let s = self.data.get(self.pos..self.pos + n).ok_or(E::Truncated("pickle"))?;
        self.pos += n;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, E> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, E> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn u64(&mut self) -> Result<u64, E> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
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

    fn top(&mut self) -> Result<&mut Value, E> {
        self.stack.last_mut().ok_or_else(|| E::Format("pickle stack underflow".into()))
    }

    fn utf8(&mut self, n: usize) -> Result<Value, E> {
        let b = self.take(n)?;
        Ok(Value::Str(String::from_utf8_lossy(b).into_owned()))
    }
}

/// Adds `items` (key, value, key, value, ...) to the dict-like value `target`.
fn set_items(target: &mut Value, items: Vec<Value>) -> Result<(), E> {
    let pairs: Vec<(Value, Value)> =
        items.chunks(2).filter(|c| c.len() == 2).map(|c| (c[0].clone(), c[1].clone())).collect();
    match target {
        Value::Dict(d) => {
            d.borrow_mut().extend(pairs);
            Ok(())
        }
        // An OrderedDict or dict subclass created by REDUCE / NEWOBJ.
        Value::Call(_, _, items) => {
            items.borrow_mut().extend(pairs);
            Ok(())
        }
        _ => Err(E::Format("pickle SETITEM(S) on a non-dict".into())),
    }
}

fn append(target: &mut Value, items: Vec<Value>) -> Result<(), E> {
    match target {
        Value::List(l) => {
            l.borrow_mut().extend(items);
            Ok(())
        }
        _ => Err(E::Format("pickle APPEND(S) on a non-list".into())),
    }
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
            b')' => m.stack.push(Value::Tuple(Vec::new())),
            b't' => {
                let items = m.pop_mark()?;
                m.stack.push(Value::Tuple(items));
            }
            0x85..=0x87 => {
                let n = usize::from(op - 0x84);
                if m.stack.len() < n {
                    return Err(E::Format("pickle TUPLEn underflow".into()));
                }
                let items = m.stack.split_off(m.stack.len() - n);
                m.stack.push(Value::Tuple(items));
            }
            b'l' => {
                let items = m.pop_mark()?;
                m.stack.push(Value::List(Rc::new(RefCell::new(items))));
            }
            b'd' => {
                let items = m.pop_mark()?;
                let mut d = Value::Dict(Rc::default());
                set_items(&mut d, items)?;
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
            b'e' => {
                let items = m.pop_mark()?;
                append(m.top()?, items)?;
            }
            0x8f => m.stack.push(Value::List(Rc::default())), // EMPTY_SET (kept as a list)
            0x90 => {
                let items = m.pop_mark()?; // ADDITEMS
                append(m.top()?, items)?;
            }
            0x91 => {
                let items = m.pop_mark()?; // FROZENSET
                m.stack.push(Value::List(Rc::new(RefCell::new(items))));
            }
            b'q' => {
                let i = u32::from(m.u8()?);
                let v = m.top()?.clone();
                m.memo.insert(i, v);
            }
            b'r' => {
                let i = m.u32()?;
                let v = m.top()?.clone();
                m.memo.insert(i, v);
            }
            0x94 => {
                let i = m.memo.len() as u32;
                let v = m.top()?.clone();
                m.memo.insert(i, v);
            }
            b'p' => {
                let i: u32 = m.line()?.trim().parse().map_err(|_| E::Format("pickle PUT index".into()))?;
                let v = m.top()?.clone();
                m.memo.insert(i, v);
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
                let v = i32::from_le_bytes(m.take(4)?.try_into().unwrap());
                m.stack.push(Value::Int(i64::from(v)));
            }
            b'K' => {
                let v = m.u8()?;
                m.stack.push(Value::Int(i64::from(v)));
            }
            b'M' => {
                let v = u16::from_le_bytes(m.take(2)?.try_into().unwrap());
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
                let v = f64::from_be_bytes(m.take(8)?.try_into().unwrap());
                m.stack.push(Value::Float(v));
            }
            b'F' => {
                let s = m.line()?;
                m.stack.push(Value::Float(s.trim().parse().map_err(|_| E::Format("pickle FLOAT".into()))?));
            }
            0x8c => {
                let n = usize::from(m.u8()?);
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            b'X' => {
                let n = m.u32()? as usize;
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            0x8d => {
                let n = m.u64()? as usize;
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            b'U' | b'T' => {
                let n = if op == b'U' { usize::from(m.u8()?) } else { m.u32()? as usize };
                let v = m.utf8(n)?;
                m.stack.push(v);
            }
            b'C' | b'B' | 0x8e => {
                let n = match op {
                    b'C' => usize::from(m.u8()?),
                    b'B' => m.u32()? as usize,
                    _ => m.u64()? as usize,
                };
                let b = m.take(n)?.to_vec();
                m.stack.push(Value::Bytes(b));
            }
            b'N' => m.stack.push(Value::None),
            0x88 => m.stack.push(Value::Bool(true)),
            0x89 => m.stack.push(Value::Bool(false)),
            b'c' => {
                let module = m.line()?;
                let name = m.line()?;
                m.stack.push(Value::Global(module, name));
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
                m.stack.push(Value::Call(Box::new(func), Box::new(args), Rc::default()));
            }
            0x92 => {
                let _kwargs = m.pop()?;
                let args = m.pop()?;
                let cls = m.pop()?;
                m.stack.push(Value::Call(Box::new(cls), Box::new(args), Rc::default()));
            }
            b'b' => {
                let state = m.pop()?;
                let obj = m.pop()?;
                m.stack.push(Value::Build(Box::new(obj), Box::new(state)));
            }
            b'Q' => {
                let pid = m.pop()?;
                m.stack.push(Value::PersId(Box::new(pid)));
            }
            b'P' => {
                let s = m.line()?;
                m.stack.push(Value::PersId(Box::new(Value::Str(s))));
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
