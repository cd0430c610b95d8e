#!/usr/bin/env python3
"""Writes the hostile-input corpus that tools/tests/hostile.rs runs through the real CLI.

    python3 tools/tests/hostile/make_corpus.py     # rewrites corpus/ and cases.tsv

Every file is small and deterministic. cases.tsv has one case per line:
    id <TAB> expect <TAB> needle <TAB> arguments
expect: `error` (exit 1 or 2, one stderr line containing needle) or `ok:<check>` (exit 0, then
the named check in hostile.rs). In arguments, {c} is this corpus folder, {o} the case's empty
output folder, {s} a folder of special files the test makes (FIFO, links to /dev/zero) and
{m} the repository's models/ folder. Only the Python standard library and Pillow (for the
JPEG files) are used.
"""

import io
import os
import pickle
import shutil
import struct
import sys
import types
import zipfile
import zlib
import json

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")
shutil.rmtree(CORPUS, ignore_errors=True)
os.makedirs(CORPUS)
cases = []


def put(name, data):
    with open(os.path.join(CORPUS, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())
    return name


def case(cid, expect, needle, args):
    assert "\t" not in args
    cases.append((cid, expect, needle, args))


# ---------------------------------------------------------------- pickles and checkpoints
# Fake torch globals so that Python's pickler writes the records torch.save writes.
torch = types.ModuleType("torch")
torch_utils = types.ModuleType("torch._utils")
sys.modules["torch"] = torch
sys.modules["torch._utils"] = torch_utils


def _rebuild_tensor_v2(*a):
    pass


_rebuild_tensor_v2.__module__ = "torch._utils"
torch_utils._rebuild_tensor_v2 = _rebuild_tensor_v2


class FloatStorage:
    pass


FloatStorage.__module__ = "torch"
torch.FloatStorage = FloatStorage


class Storage:
    def __init__(self, key, numel):
        self.key, self.numel = key, numel


class Tensor:
    def __init__(self, storage, offset, shape, stride):
        self.args = (storage, offset, tuple(shape), tuple(stride), False, {})

    def __reduce__(self):
        return (_rebuild_tensor_v2, self.args)


class TorchPickler(pickle.Pickler):
    def persistent_id(self, obj):
        if isinstance(obj, Storage):
            return ("storage", FloatStorage, obj.key, "cpu", obj.numel)
        return None


def torch_pickle(obj):
    buf = io.BytesIO()
    TorchPickler(buf, protocol=2).dump(obj)
    return buf.getvalue()


def ckpt(pkl, storages=None, root="archive", order=b"little"):
    """A torch.save zip (stored entries, real CRC-32s)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        z.writestr(f"{root}/data.pkl", pkl)
        z.writestr(f"{root}/byteorder", order)
        for key, data in (storages or {}).items():
            z.writestr(f"{root}/data/{key}", data)
    return buf.getvalue()


def floats(n):
    return struct.pack(f"<{n}f", *[0.25 * i for i in range(n)])


def tensor_ckpt(shape, stride, offset=0, numel=4, hp=None, name="w"):
    sd = {f"ema_model.denoise_fn.{name}": Tensor(Storage("0", numel), offset, shape, stride)}
    obj = {"state_dict": sd, "hyper_parameters": hp if hp is not None else {}}
    return ckpt(torch_pickle(obj), {"0": floats(numel)})


def convert_error(cid, data, needle, ext="ckpt"):
    name = put(f"{cid}.{ext}", data)
    case(cid, "error", needle, f"convert {{c}}/{name} -o {{o}}/out.safetensors")


# Pickle bombs: raw opcode streams inside a valid archive.
def raw(ops):
    return ckpt(ops)


convert_error("pkl_nested_tuples_100k", raw(b"\x80\x02K\x00" + b"\x85" * 100_000 + b"."), "deeper than")
convert_error("pkl_nested_marks_100k", raw(b"\x80\x02" + b"(" * 100_000 + b"t" * 100_000 + b"."), "deeper than")
convert_error("pkl_nested_lists_100k", raw(b"\x80\x02" + b"]" * 50_000 + b"a" * 49_999 + b"."), "deeper than")
convert_error("pkl_nested_dicts", raw(b"\x80\x02}" + b"K\x00}" * 30_000 + b"s" * 30_000 + b"."), "deeper than")
convert_error("pkl_dup_bomb_40", raw(b"\x80\x02K\x01" + b"2\x86" * 40 + b"."), "state_dict")
bomb = 1
for _ in range(60):
    bomb = (bomb, bomb)
convert_error("pkl_dup_bomb_60_in_hp", tensor_ckpt((4,), (1,), hp={"image_size": 32, "bomb": bomb}),
              "hyper_parameters hold more than")
convert_error("pkl_memo_bomb", raw(b"\x80\x02K\x01q\x00" + b"h\x00h\x00\x86q\x00" * 64 + b"."), "state_dict")
convert_error("pkl_list_cycle", raw(b"\x80\x02]q\x00h\x00a."), "already stored")
convert_error("pkl_dict_cycle", raw(b"\x80\x02}q\x00X\x01\x00\x00\x00kh\x00\x85s."), "already stored")
convert_error("pkl_unicode8_huge", raw(b"\x80\x02\x8d" + struct.pack("<Q", 2**64 - 1) + b"."), "truncated")
convert_error("pkl_bytes8_huge", raw(b"\x80\x02\x8e" + struct.pack("<Q", 2**62) + b"."), "truncated")
convert_error("pkl_binunicode_huge", raw(b"\x80\x02X\xff\xff\xff\xffab."), "truncated")
convert_error("pkl_long4_huge", raw(b"\x80\x02\x8b\xff\xff\xff\x7f."), "truncated")
convert_error("pkl_long1_wide", raw(b"\x80\x02\x8a\x09" + b"\x01" * 9 + b"."), "wider than 64")
convert_error("pkl_memo_missing", raw(b"\x80\x02h\x07."), "memo 7 missing")
convert_error("pkl_stack_underflow", raw(b"\x80\x02\x86."), "underflow")
convert_error("pkl_pop_empty", raw(b"\x80\x020."), "underflow")
convert_error("pkl_mark_missing", raw(b"\x80\x02t."), "MARK")
convert_error("pkl_bad_opcode", raw(b"\x80\x02\xff."), "opcode 0xff")
convert_error("pkl_empty", raw(b""), "truncated")
convert_error("pkl_no_stop", raw(b"\x80\x02K\x01"), "truncated")
convert_error("pkl_setitem_on_int", raw(b"\x80\x02K\x01K\x02K\x03s."), "non-dict")
convert_error("pkl_append_on_int", raw(b"\x80\x02K\x01K\x02a."), "non-list")
convert_error("pkl_stack_global_ints", raw(b"\x80\x02K\x01K\x02\x93."), "STACK_GLOBAL")
convert_error("pkl_int_text_garbage", raw(b"\x80\x02Iabc\n."), "INT")
convert_error("pkl_float_text_garbage", raw(b"\x80\x02Fxyz\n."), "FLOAT")
convert_error("pkl_get_line_garbage", raw(b"\x80\x02gxx\n."), "GET")
convert_error("pkl_frame_huge", raw(b"\x80\x04\x95" + struct.pack("<Q", 2**63) + b"N."), "state_dict")
convert_error("pkl_no_state_dict", raw(b"\x80\x02K\x05."), "state_dict")
convert_error("pkl_tuple_as_root", raw(b"\x80\x02)."), "state_dict")



def uni(text):
    b = text.encode()
    return b"X" + struct.pack("<I", len(b)) + b


# A real tensor plus 100,000 nested tuples in hyper_parameters: without the depth limit the
# recursive readers (Hyper, Drop) overflow the stack.
tensor_ops = (b"ctorch._utils\n_rebuild_tensor_v2\n((" + uni("storage") + b"ctorch\nFloatStorage\n" + uni("0")
              + uni("cpu") + b"K\x04tQK\x00K\x04\x85K\x01\x85\x89}tR")
deep_hp = (b"\x80\x02}" + uni("state_dict") + b"}" + uni("ema_model.denoise_fn.w") + tensor_ops + b"s"
           + uni("hyper_parameters") + b"}" + uni("k") + b"K\x00" + b"\x85" * 100_000 + b"ss.")
convert_error("pkl_nested_in_hyper_parameters", ckpt(deep_hp, {"0": floats(4)}), "deeper than")

# Tensor records.
convert_error("tensor_negative_dim", tensor_ckpt((-1,), (1,)), "negative")
convert_error("tensor_negative_stride", tensor_ckpt((2,), (-1,)), "negative")
convert_error("tensor_negative_offset", tensor_ckpt((2,), (1,), offset=-3), "negative")
convert_error("tensor_overflow_shape", tensor_ckpt((2**62, 2**62), (1, 1)), "more elements than memory")
convert_error("tensor_absurd_shape", tensor_ckpt((100000, 100000, 1000), (1, 1, 1)), "elements")
convert_error("tensor_stride0_bomb", tensor_ckpt((300_000_000,), (0,)), "elements")
convert_error("tensor_stride_beyond", tensor_ckpt((4,), (2,)), "beyond the storage")
convert_error("tensor_offset_beyond", tensor_ckpt((2,), (1,), offset=3), "beyond the storage")
convert_error("tensor_huge_stride", tensor_ckpt((2,), (2**62,)), "beyond the storage")
convert_error("tensor_rank_9", tensor_ckpt((1,) * 9, (1,) * 9), "rank 9")
convert_error("tensor_rank_mismatch", tensor_ckpt((2, 2), (1,)), "differ in rank")
convert_error("tensor_0d_vector", tensor_ckpt((), (), numel=1, hp={"upfactor": 2, "base_channels": 2},
                                             name="time_pos_emb.weights"), "has shape []")
convert_error("tensor_0d_input_emb", tensor_ckpt((), (), numel=1, hp={"upfactor": 2}, name="input_emb.weights"),
              "base_channels")
convert_error("tensor_storage_missing",
              ckpt(torch_pickle({"state_dict": {"ema_model.denoise_fn.w": Tensor(Storage("9", 4), 0, (4,), (1,))}})),
              "storage 9 missing")
convert_error("tensor_not_float",
              ckpt(torch_pickle({"state_dict": {"ema_model.denoise_fn.w": 5}})), "not a reduce")
convert_error("tensor_shared_storage_bomb",
              ckpt(torch_pickle({"state_dict": {f"ema_model.denoise_fn.w{i}": Tensor(Storage("0", 4096), 0, (4096,), (1,))
                                                for i in range(400)}}), {"0": floats(4096)}),
              "exceed what the")

# Config values: refused by convert with the key named.
for key, value, stage_hp in [
    ("num_heads", "abc", {}), ("num_heads", -1, {}), ("num_heads", 0, {}), ("num_heads", 1000, {}),
    ("image_size", 4096, {}), ("image_size", 12, {}), ("attention_resolutions", "16,x", {}),
    ("use_text_condition", "maybe", {}), ("noise_schedule", "quadratic", {}),
    ("upfactor", 0, {"base_channels": 2}), ("upfactor", 3, {"base_channels": 2}),
    ("upfactor", 1e6, {"base_channels": 2}), ("sdf_clip_value", -1.0, {"upfactor": 2, "base_channels": 2}),
    ("base_channels", -4, {"upfactor": 2}), ("base_size", 7, {"upfactor": 2, "base_channels": 2}),
]:
    hp = dict(stage_hp)
    hp[key] = value
    if key != "image_size" and "upfactor" not in hp:
        hp["image_size"] = 32
    cid = f"config_{key}_{str(value).replace('.', '_').replace(',', '_').replace('-', 'minus')}"
    convert_error(cid, tensor_ckpt((4,), (1,), hp=hp), key)

# Zip records.
good = tensor_ckpt((4,), (1,))
convert_error("zip_not_zip", b"this is not a zip file at all, but it is long enough", "not a zip archive")
convert_error("zip_empty", b"", "not a zip archive")
for cut in [30, 60, 100, 200, len(good) // 2, len(good) - 30, len(good) - 1]:
    convert_error(f"zip_truncated_{cut}", good[:cut], "ckpt")
# Flipped bytes: in data.pkl and in the tensor data; the CRC-32 names the entry.
pkl_at = good.index(b"\x80\x02")
convert_error("zip_flip_in_pickle", good[:pkl_at + 5] + bytes([good[pkl_at + 5] ^ 1]) + good[pkl_at + 6:], "CRC-32")
data_at = good.index(floats(4))
convert_error("zip_flip_in_tensor", good[:data_at + 5] + bytes([good[data_at + 5] ^ 0x40]) + good[data_at + 6:], "CRC-32")
eocd = good.rindex(b"PK\x05\x06")
cd = struct.unpack_from("<I", good, eocd + 16)[0]


def patched(at, fmt, value, src=good):
    b = bytearray(src)
    struct.pack_into(fmt, b, at, value)
    return bytes(b)


convert_error("zip_count_huge", patched(eocd + 10, "<H", 0xFFFF), "more than the file can hold")
convert_error("zip_dir_beyond", patched(eocd + 16, "<I", 0xFFFFFF00), "beyond the end")
convert_error("zip_size_huge", patched(cd + 20, "<I", 0x7FFFFFF0), "sizes differ")
convert_error("zip_both_sizes_huge", patched(cd + 24, "<I", 0x7FFFFFF0, patched(cd + 20, "<I", 0x7FFFFFF0)), "run past the end")
convert_error("zip_local_beyond", patched(cd + 42, "<I", 0x7FFFFFF0), "beyond the end")
convert_error("zip_compressed", patched(cd + 10, "<H", 8), "compressed")
convert_error("zip_name_len_huge", patched(cd + 28, "<H", 0xFFFF), "ckpt")
convert_error("zip_extra_len_huge", patched(cd + 30, "<H", 0xFFFF), "ckpt")
convert_error("zip_bad_dir_signature", patched(cd, "<I", 0x12345678), "central directory")


def zip64_ckpt(size):
    """One stored entry whose sizes live in a zip64 extra field."""
    name = b"archive/data.pkl"
    payload = b"\x80\x02K\x01."
    crc = zlib.crc32(payload)
    local = struct.pack("<IHHHHHIIIHH", 0x04034B50, 45, 0, 0, 0, 0, crc, 0xFFFFFFFF, 0xFFFFFFFF, len(name), 20)
    local += name + struct.pack("<HHQQ", 1, 16, size, size) + payload
    extra = struct.pack("<HHQQ", 1, 16, size, size)
    central = struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 45, 45, 0, 0, 0, 0, crc, 0xFFFFFFFF, 0xFFFFFFFF,
                          len(name), len(extra), 0, 0, 0, 0, 0) + name + extra
    cd_at = len(local)
    z64 = struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, 45, 45, 0, 0, 1, 1, len(central), cd_at)
    z64_at = cd_at + len(central)
    loc = struct.pack("<IIQI", 0x07064B50, 0, z64_at, 1)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 0xFFFF, 0xFFFF, len(central), 0xFFFFFFFF, 0)
    return local + central + z64 + loc + end


convert_error("zip64_size_max", zip64_ckpt(2**64 - 1), "run past the end")
convert_error("zip64_size_2_63", zip64_ckpt(2**63), "run past the end")
convert_error("zip64_size_small_lie", zip64_ckpt(1000), "run past the end")
b = bytearray(zip64_ckpt(7))
struct.pack_into("<Q", b, len(b) - 22 - 20 + 8, 2**64 - 5)
convert_error("zip64_record_offset_max", bytes(b), "beyond the end")
convert_error("zip_big_endian", ckpt(b"\x80\x02K\x01.", order=b"big"), "big-endian")
convert_error("zip_no_pickle", ckpt(b"").replace(b"data.pkl", b"data.pkx"), "no data.pkl")
# convert-vit reads the same archives.
name = put("vit_nested.pt", raw(b"\x80\x02K\x00" + b"\x85" * 100_000 + b"."))
case("vit_nested_tuples", "error", "deeper than", f"convert-vit {{c}}/{name} -o {{o}}/vit.safetensors")
name = put("vit_flip.pt", good[:data_at + 1] + bytes([good[data_at + 1] ^ 0x10]) + good[data_at + 2:])
case("vit_flip", "error", "CRC-32", f"convert-vit {{c}}/{name} -o {{o}}/vit.safetensors")
name = put("vit_garbage.safetensors", b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all}")
case("vit_garbage", "error", "vit_garbage", f"convert-vit {{c}}/{name} -o {{o}}/vit.safetensors")


# ---------------------------------------------------------------- model files (safetensors)
def safetensors(meta, tensors=None):
    header = {"__metadata__": meta}
    data = b""
    for name, (shape, values) in (tensors or {}).items():
        raw_ = struct.pack(f"<{len(values)}f", *values)
        header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [len(data), len(data) + len(raw_)]}
        data += raw_
    h = json.dumps(header).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + data


def model(stage, config):
    meta = {"format": "las-vk model", "format_version": "1", "stage": stage}
    meta.update({f"config.{k}": v for k, v in config.items()})
    return safetensors(meta, {"w": ([1], [0.5])})


for key, value, stage in [
    ("num_heads", "abc", "occupancy"), ("num_heads", "-1", "occupancy"), ("num_heads", "0", "occupancy"),
    ("image_size", "4096", "occupancy"), ("image_size", "abc", "occupancy"),
    ("attention_resolutions", "[16, x]", "occupancy"), ("with_attention", "perhaps", "occupancy"),
    ("upfactor", "0", "sdf"), ("upfactor", "3", "sdf"), ("upfactor", "1e6", "sdf"),
    ("sdf_clip_value", "nan", "sdf"), ("sdf_clip_value", "-0.05", "sdf"), ("base_size", "4096", "sdf"),
    ("base_channels", "abc", "sdf"), ("base_channels", "99999999999999999999", "sdf"),
    ("noise_schedule", "quadratic", "sdf"),
]:
    cid = f"model_{stage}_{key}_{value}".replace("-", "minus").replace("[", "").replace("]", "").replace(",", "").replace(" ", "_").replace(".", "_")
    name = put(f"{cid}.safetensors", model(stage, {key: value}))
    case(cid, "error", key, f"forward --model {{c}}/{name} --x {{c}}/x_occ.npy --log-snr 0 --out {{o}}/y.npy")
for cid, data, needle in [
    ("model_truncated_header", struct.pack("<Q", 1 << 40) + b"{}", "truncated"),
    ("model_short", b"\x01\x02", "not a safetensors"),
    ("model_not_ours", safetensors({"format": "something"}), "not a las-vk model"),
    ("model_bad_version", safetensors({"format": "las-vk model", "format_version": "9", "stage": "sdf"}), "version 9"),
    ("model_bad_stage", safetensors({"format": "las-vk model", "format_version": "1", "stage": "mesh"}), "unknown stage"),
    ("model_nan", safetensors({"format": "las-vk model", "format_version": "1", "stage": "sdf"},
                              {"w": ([2], [float("nan"), 1.0])}), "NaN"),
    ("model_json_garbage", struct.pack("<Q", 8) + b"{{{{{{{{", "not a safetensors"),
]:
    name = put(f"{cid}.safetensors", data)
    case(cid, "error", "safetensors", f"forward --model {{c}}/{name} --x {{c}}/x_occ.npy --log-snr 0 --out {{o}}/y.npy")
    cases[-1] = (cid, "error", needle, cases[-1][3])
# Model counts.
case("model_three", "error", "--model", "sample --model {m}/occupancy.safetensors --model {m}/sdf.safetensors --model {m}/sdf.safetensors --out {o}")
case("model_one_full", "error", "--model", "sample --model {m}/occupancy.safetensors --out {o}")
case("model_two_same_stage", "error", "occupancy", "sample --model {m}/sdf.safetensors --model {m}/sdf.safetensors --out {o}")
case("model_dev_zero", "error", "/dev/zero", "sample --model /dev/zero --model /dev/zero --out {o}")
case("model_fifo", "error", "fifo", "sample --model {s}/fifo --model {m}/sdf.safetensors --out {o}")
case("model_folder", "error", "corpus", "forward --model {c} --x {c}/x_occ.npy --log-snr 0 --out {o}/y.npy")


# ---------------------------------------------------------------- .npy and forward outputs
def npy(descr, shape, payload):
    header = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, shape)
    header += " " * (-(10 + len(header) + 1) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + payload


put("x_occ.npy", npy("<f4", "(1, 1, 32, 32, 32)", struct.pack("<f", 0.1) * 32**3))
nan_x = bytearray(npy("<f4", "(1, 1, 32, 32, 32)", struct.pack("<f", 0.1) * 32**3))
struct.pack_into("<f", nan_x, len(nan_x) - 400, float("nan"))
put("x_nan.npy", bytes(nan_x))
inf_x = bytearray(nan_x)
struct.pack_into("<f", inf_x, len(inf_x) - 400, float("inf"))
put("x_inf.npy", bytes(inf_x))
put("lsnr_nan.npy", npy("<f4", "(1,)", struct.pack("<f", float("nan"))))
fwd = "forward --model {m}/occupancy.safetensors --category chair --out {o}/y.npy"
case("forward_x_nan", "error", "--x", fwd + " --x {c}/x_nan.npy --log-snr 0")
case("forward_x_inf", "error", "--x", fwd + " --x {c}/x_inf.npy --log-snr 0")
case("forward_log_snr_nan", "error", "--log-snr", fwd + " --x {c}/x_occ.npy --log-snr nan")
case("forward_log_snr_inf", "error", "--log-snr", fwd + " --x {c}/x_occ.npy --log-snr inf")
case("forward_log_snr_npy_nan", "error", "--log-snr", fwd + " --x {c}/x_occ.npy --log-snr {c}/lsnr_nan.npy")
case("forward_self_cond_nan", "error", "--self-cond", fwd + " --x {c}/x_occ.npy --log-snr 0 --self-cond {c}/x_nan.npy")
for cid, data in [
    ("npy_shape_overflow", npy("<f4", "(4294967296, 4294967296, 4294967296)", b"")),
    ("npy_shape_huge", npy("<f4", "(1000000000,)", b"\0" * 16)),
    ("npy_shape_negative", npy("<f4", "(-1,)", b"")),
    ("npy_header_len_huge", b"\x93NUMPY\x02\x00\xff\xff\xff\xff{}"),
    ("npy_bad_descr", npy(">f4", "(1,)", b"\0" * 4)),
    ("npy_garbage", b"\x93NUMPY"),
]:
    name = put(f"{cid}.npy", data)
    case(cid, "error", name, fwd + f" --x {{c}}/{name} --log-snr 0")
case("vit_features_out_is_folder", "error", "folder",
     "vit-features --vit {m}/sketch_vit.safetensors --white -o {s}/folder")
case("forward_x_fifo", "error", "fifo", fwd + " --x {s}/fifo --log-snr 0")
case("forward_out_is_folder", "error", "folder", fwd.replace("{o}/y.npy", "{s}/folder") + " --x {c}/x_occ.npy --log-snr 0")


# ---------------------------------------------------------------- images
def png(w, h, depth, ctype, raw_rows, cut=None):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0))
    data += chunk(b"IDAT", zlib.compress(raw_rows, 9)) + chunk(b"IEND", b"")
    return data[:cut] if cut else data


def gray_rows(w, h, value=255):
    return (b"\0" + bytes([value]) * w) * h


sketch_img = bytearray(gray_rows(300, 200))
for y in range(50, 150):
    sketch_img[y * 301 + 1 + 150] = 0
put("sketch_ok.png", png(300, 200, 8, 0, bytes(sketch_img)))
images = [
    ("img_60000x1.png", png(60000, 1, 8, 0, gray_rows(60000, 1)), "pixels"),
    ("img_1x60000.png", png(1, 60000, 8, 0, gray_rows(1, 60000)), "pixels"),
    ("img_8000x100.png", png(8000, 100, 8, 0, gray_rows(8000, 100)), "long side"),
    ("img_20000sq_1bit.png", png(20000, 20000, 1, 0, (b"\0" + b"\xff" * 2500) * 20000), "too large"),
    ("img_header_only_huge.png", png(100000, 100000, 8, 2, b"", cut=33), "img_header_only_huge"),
    ("img_huge_idat_stub.png", png(100000, 100000, 8, 2, b"\0" * 64), "too large"),
    ("img_zero_width.png", png(0, 10, 8, 0, b""), "img_zero_width"),
    ("img_truncated.png", png(300, 200, 8, 0, bytes(sketch_img), cut=80), "img_truncated"),
    ("img_bad_crc.png", png(300, 200, 8, 0, bytes(sketch_img))[:29] + b"\0\0\0\0" + png(300, 200, 8, 0, bytes(sketch_img))[33:], "img_bad_crc"),
    ("img_garbage.png", b"\x89PNG\r\n\x1a\n" + b"garbage" * 5, "img_garbage"),
    ("img_text.png", b"hello, this is not an image\n", "img_text"),
    ("img_empty.png", b"", "img_empty"),
]
try:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (240, 240), (255, 255, 255)).save(buf, "JPEG", quality=90)
    jpeg = buf.getvalue()
    put("sketch_ok.jpg", jpeg)
    images += [
        ("img_truncated_half.jpg", jpeg[: len(jpeg) // 2], "truncated JPEG"),
        ("img_truncated_end.jpg", jpeg[:-2], "truncated JPEG"),
        ("img_truncated_header.jpg", jpeg[:100], "img_truncated_header"),
    ]
except ImportError:
    sys.exit("Pillow is needed for the JPEG files")
for name, data, needle in images:
    put(name, data)
    cid = name.rsplit(".", 1)[0] + "_" + name.rsplit(".", 1)[1]
    case(cid, "error", needle, f"eval-sketch --sketch {{c}}/{name} --view side-left {{c}}/tetra.obj")
    case(cid + "_vit", "error", needle, f"vit-features --vit {{m}}/sketch_vit.safetensors {{c}}/{name} -o {{o}}/f.npy")
case("img_fifo", "error", "fifo", "eval-sketch --sketch {s}/fifo --view side-left {c}/tetra.obj")
case("img_dev_zero", "error", "zero.png", "eval-sketch --sketch {s}/zero.png --view side-left {c}/tetra.obj")
case("sketch_jpeg_ok", "ok:json", "", "eval-sketch --sketch {c}/sketch_ok.jpg --view side-left {c}/tetra.obj -o {o}/s.json")
case("sketch_png_ok", "ok:json", "", "eval-sketch --sketch {c}/sketch_ok.png --view side-left {c}/tetra.obj -o {o}/s.json")


# ---------------------------------------------------------------- meshes
put("tetra.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
put("tetra_negative.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf -4 -2 -3\nf -4 -3 -1\nf -4 -1 -2\nf -3 -2 -1\n")
put("tetra_mixed.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 -1 2\nv 0 0 1\nf 1 2 -1\nf 1 -1 3\nf 2 3 -1\n")
case("obj_negative_indices", "ok:same-render:tetra.obj", "", "render {c}/tetra_negative.obj -o {o}/out.png --size 64")
case("obj_mixed_indices", "ok:same-render:tetra.obj", "", "render {c}/tetra_mixed.obj -o {o}/out.png --size 64")
meshes = [
    ("obj_empty.obj", "", "no triangles"),
    ("obj_only_vertices.obj", "v 0 0 0\nv 1 0 0\n", "no triangles"),
    ("obj_index_zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4"),
    ("obj_index_beyond.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "beyond"),
    ("obj_negative_beyond.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n", "out of range"),
    ("obj_index_huge.obj", "v 0 0 0\nf 1 1 99999999999999\n", "out of range"),
    ("obj_nan_vertex.obj", "v 0 nan 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
    ("obj_inf_vertex.obj", "v 0 inf 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
    ("obj_two_index_face.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3"),
    ("obj_binary.obj", b"\xff\xfe\x00v 1 2 3", "not a text OBJ"),
    ("ply_index_minus2.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n", "face index -2"),
    ("ply_index_beyond.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "beyond"),
    ("ply_index_fraction.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar float vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 1.5\n", "face index 1.5"),
    ("ply_count_huge.ply", "ply\nformat ascii 1.0\nelement vertex 18446744073709551615\nproperty float x\nend_header\n0\n", "claims"),
    ("ply_count_no_props.ply", "ply\nformat ascii 1.0\nelement vertex 999999999999\nend_header\n", "claims"),
    ("ply_list_len_negative.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list char int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n-3 0 1 2\n", "list length"),
    ("ply_binary_truncated.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 20\nproperty float x\nproperty float y\nproperty float z\nend_header\n" + b"\0" * 100, "truncated"),
    ("ply_no_end_header.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "end_header"),
    ("ply_big_endian.ply", "ply\nformat binary_big_endian 1.0\nend_header\n", "binary_big_endian"),
    ("ply_bad_type.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n0\n", "quad"),
    ("ply_empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nelement face 0\nend_header\n", "no triangles"),
    ("mesh_unknown.stl", "solid x\n", "unknown mesh format"),
]


def gltf(doc):
    return json.dumps(doc)


tri = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
tri_uri = "data:application/octet-stream;base64," + __import__("base64").b64encode(tri).decode()


def tri_doc(uri=tri_uri, length=36, nodes=None, scene_nodes=(0,), accessor=None):
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": list(scene_nodes)}],
        "nodes": nodes if nodes is not None else [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"uri": uri, "byteLength": length}],
        "bufferViews": [{"buffer": 0, "byteLength": length}],
        "accessors": [accessor or {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                                   "min": [0, 0, 0], "max": [1, 1, 0]}],
    }


put("tri.bin", tri)
put("gltf_link.gltf", gltf(tri_doc(uri="escape.bin")))
os.makedirs(os.path.join(CORPUS, "sub"), exist_ok=True)
put("sub/inner.gltf", gltf(tri_doc(uri="../tri.bin")))
put("gltf_ok_relative.gltf", gltf(tri_doc(uri="tri.bin")))
put("gltf_ok_data_uri.gltf", gltf(tri_doc()))
case("gltf_relative_buffer_ok", "ok:same-render:gltf_ok_data_uri.gltf", "", "render {c}/gltf_ok_relative.gltf -o {o}/out.png --size 64")
case("gltf_percent_encoded_ok", "ok:png", "", "render {c}/gltf_ok_percent.gltf -o {o}/out.png --size 64")
put("gltf_ok_percent.gltf", gltf(tri_doc(uri="tr%69.bin")))
self_child = '{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"children":[0]}]}'
dag = [{"children": [i + 1, i + 1]} for i in range(40)] + [{"mesh": 0}]
meshes += [
    ("gltf_self_child.gltf", self_child, "occurs twice"),
    ("gltf_two_cycle.gltf", gltf(tri_doc(nodes=[{"children": [1]}, {"children": [0], "mesh": 0}])), "occurs twice"),
    ("gltf_dag_40.gltf", gltf(tri_doc(nodes=dag)), "occurs twice"),
    ("gltf_scene_repeats.gltf", gltf(tri_doc(scene_nodes=[0] * 1000)), "occurs twice"),
    ("gltf_uri_etc_passwd.gltf", gltf(tri_doc(uri="/etc/passwd")), "refused"),
    ("gltf_uri_dotdot.gltf", gltf(tri_doc(uri="../../../../etc/passwd")), "refused"),
    ("gltf_uri_file_scheme.gltf", gltf(tri_doc(uri="file:///etc/passwd")), "refused"),
    ("gltf_uri_dev_zero.gltf", gltf(tri_doc(uri="/dev/zero")), "refused"),
    ("gltf_uri_percent_dotdot.gltf", gltf(tri_doc(uri="%2e%2e/%2e%2e/etc/passwd")), "refused"),
    ("gltf_uri_http.gltf", gltf(tri_doc(uri="http://example.com/x.bin")), "refused"),
    ("gltf_uri_missing.gltf", gltf(tri_doc(uri="missing.bin")), "missing.bin"),
    ("gltf_uri_folder.gltf", gltf(tri_doc(uri="sub")), "sub"),
    ("gltf_bad_data_uri.gltf", gltf(tri_doc(uri="data:application/octet-stream;base64,@@@@")), "decode"),
    ("gltf_short_buffer.gltf", gltf(tri_doc(length=3600)), "byteLength"),
    ("gltf_accessor_beyond.gltf", gltf(tri_doc(accessor={"bufferView": 0, "componentType": 5126, "count": 3000,
                                                          "type": "VEC3"})), "gltf_accessor_beyond"),
    ("gltf_position_accessor_missing.gltf",
     '{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],"meshes":[{"primitives":[{"attributes":{"POSITION":5}}]}]}',
     "accessor 5 does not exist"),
    ("gltf_no_scene.gltf", '{"asset":{"version":"2.0"}}', "no scene"),
    ("gltf_garbage.gltf", "{ this is not json", "not a readable glTF"),
    ("gltf_empty_mesh.gltf", '{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{}]}', "no triangles"),
    ("glb_garbage.glb", b"glTF\x02\x00\x00\x00" + b"\xff" * 12, "not a readable glTF"),
    ("glb_chunk_huge.glb", b"glTF\x02\x00\x00\x00\x20\x00\x00\x00\xff\xff\xff\x7fJSON{}", "not a readable glTF"),
]
# The escape through a symlink is made by the test ({s}/link_out.gltf); the inner file
# reaching its parent folder is refused too.
case("gltf_inner_dotdot", "error", "refused", "render {c}/sub/inner.gltf -o {o}/out.png")
for name, data, needle in meshes:
    put(name, data)
    cid = name.replace(".", "_")
    case(cid, "error", needle, f"render {{c}}/{name} -o {{o}}/out.png --size 32")
for name in ["obj_empty.obj", "ply_index_minus2.ply", "gltf_self_child.gltf", "gltf_uri_etc_passwd.gltf"]:
    cid = name.replace(".", "_")
    case(cid + "_sketch", "error", name, f"sketch {{c}}/{name} -o {{o}}/out.png")
    case(cid + "_eval_sketch", "error", name, f"eval-sketch --sketch {{c}}/sketch_ok.png --view side-left {{c}}/{name}")
os.makedirs(os.path.join(CORPUS, "evalset", "chair"), exist_ok=True)
put("evalset/chair/bad.obj", "")
case("eval_empty_mesh", "error", "bad.obj", "eval {c}/evalset {c}/evalset --points 64")
case("mesh_dev_zero", "error", "zero.obj", "render {s}/zero.obj -o {o}/out.png")
case("mesh_fifo", "error", "fifo", "render {s}/fifo -o {o}/out.png")
case("gltf_symlink_escape", "error", "refused", "render {s}/link_out.gltf -o {o}/out.png")

# ---------------------------------------------------------------- counts and sizes
flags = [
    ("sample", "--num", ["0", "65", "4294967297", "18446744073709551615", "-1", "abc"]),
    ("sample", "--steps", ["0", "1001", "1000000000"]),
    ("sample", "--sdf-steps", ["0", "1000000000"]),
    ("sample", "--vit-heads", ["0", "100000"]),
    ("sample", "--size", ["0", "8193", "4294967296"]),
    ("sample", "--supersample", ["0", "5"]),
    ("dataset procedural --out {o}/d", "--res", ["4096", "0", "7", "18446744073709551615"]),
    ("dataset procedural --out {o}/d", "--per-category", ["18446744073709551615", "100001"]),
    ("dataset procedural --out {o}/d", "--held-out", ["18446744073709551615"]),
    ("eval {c}/evalset {c}/evalset", "--points", ["100000000", "0"]),
    ("eval {c}/evalset {c}/evalset", "--threads", ["0", "100000"]),
    ("render {c}/tetra.obj -o {o}/out.png", "--size", ["0", "8193"]),
    ("render {c}/tetra.obj -o {o}/out.png", "--supersample", ["0", "5"]),
    ("render {c}/tetra.obj -o {o}/out.png", "--columns", ["0", "100000"]),
    ("profile", "--top", ["0", "18446744073709551615"]),
    ("profile", "--warmup", ["1000"]),
    ("convert-vit {m}/sketch_vit.safetensors -o {o}/v.safetensors", "--vit-heads", ["0", "1000"]),
    ("vit-features --vit {m}/sketch_vit.safetensors --white -o {o}/f.npy", "--vit-heads", ["0"]),
]
for cmd, flag, values in flags:
    for v in values:
        cid = f"flag_{cmd.split()[0]}_{flag.strip('-')}_{v.replace('-', 'minus')}"
        case(cid, "error", flag, f"{cmd} {flag}={v}")
case("flag_dataset_res_not_multiple", "error", "--res", "dataset procedural --out {o}/d --res 12")
case("flag_render_size_device", "either:png", "--size", "render {c}/tetra.obj -o {o}/out.png --size 8192")
case("flag_sample_guidance_nan", "error", "--guidance", "sample --guidance nan --out {o}")
case("flag_kernel_size_nan", "error", "--kernel-size", "sample --sketch {c}/sketch_ok.png --view side-left --kernel-size nan --out {o}")
case("flag_kernel_size_small", "error", "--kernel-size", "sample --sketch {c}/sketch_ok.png --view side-left --kernel-size 0.5 --out {o}")
case("flag_pipeline_cache_dev_zero", "error", "--pipeline-cache", "--pipeline-cache /dev/zero devices")
case("flag_pipeline_cache_folder", "error", "--pipeline-cache", "--pipeline-cache {c} render {c}/tetra.obj -o {o}/out.png")
case("flag_pipeline_cache_fifo", "error", "--pipeline-cache", "--pipeline-cache {s}/fifo devices")
case("render_ok", "ok:png", "", "render {c}/tetra.obj -o {o}/out.png --size 48 --supersample 2")

# ---------------------------------------------------------------- write it all
if __name__ == "__main__":
    pass
with open(os.path.join(HERE, "cases.tsv"), "w") as f:
    f.write("# id\texpect\tneedle\targuments (generated by make_corpus.py)\n")
    ids = set()
    for cid, expect, needle, args in cases:
        assert cid not in ids, cid
        ids.add(cid)
        f.write(f"{cid}\t{expect}\t{needle}\t{args}\n")
print(f"{len(cases)} cases, {len(os.listdir(CORPUS))} files in {CORPUS}")
