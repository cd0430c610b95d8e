"""What both trainers share: the log-SNR schedule, command-line options, resumable training
state, the EMA update, loss logging and the las-vk model file export."""

import argparse
import os
import time

import torch
from safetensors.torch import save_file


def log_snr(t):
    """The official linear log-SNR schedule."""
    return -torch.log(torch.expm1(1e-4 + 10 * t * t))


def diffuse(x0):
    """A training pair at random times: (log-SNR per sample, x_t = alpha x0 + sigma eps)."""
    ls = log_snr(torch.rand(x0.shape[0]))
    shape = (-1,) + (1,) * (x0.dim() - 1)
    alpha, sigma = torch.sigmoid(ls).sqrt().view(shape), torch.sigmoid(-ls).sqrt().view(shape)
    return ls, alpha * x0 + sigma * torch.randn_like(x0)


def arguments(doc, base, batch):
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--data", required=True, help="output of `las-vk dataset procedural`")
    ap.add_argument("--out", required=True, help="las-vk model file to write")
    ap.add_argument("--base", type=int, default=base)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=batch)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", help="training state (`<out>.train.pt`) to continue from")
    ap.add_argument("--save-every", type=int, default=500)
    return ap


class Trainer:
    """AdamW + EMA around `net`, resumable; `step(loss)` logs and saves on schedule.

    The EMA decay warms up as min(0.999, (1 + s) / (10 + s)) so that a short CPU run's average
    is not dominated by its first, untrained weights (the official 0.999 is reached at s = 8991).
    The loss log is the mean over the last 50 steps, printed and appended to `<out>.loss.tsv`."""

    def __init__(self, net, ema, args, export):
        self.net, self.ema, self.args, self.export = net, ema, args, export
        ema.load_state_dict(net.state_dict())
        self.opt = torch.optim.AdamW(net.parameters(), lr=args.lr)
        self.step_count = 0
        self.recent = []
        if args.resume:
            state = torch.load(args.resume)
            net.load_state_dict(state["net"])
            ema.load_state_dict(state["ema"])
            self.opt.load_state_dict(state["opt"])
            self.step_count = state["step"]
        self.t0 = time.time()

    def running(self):
        return self.step_count < self.args.steps

    def step(self, loss, clip=None):
        self.opt.zero_grad()
        loss.backward()
        if clip is not None:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), clip)
        self.opt.step()
        decay = min(0.999, (1 + self.step_count) / (10 + self.step_count))
        with torch.no_grad():
            for pe, p in zip(self.ema.parameters(), self.net.parameters()):
                pe.mul_(decay).add_(p, alpha=1 - decay)
        self.step_count += 1
        self.recent.append(loss.item())
        s, args = self.step_count, self.args
        if s % 50 == 0 or s == args.steps:
            mean, minutes = sum(self.recent) / len(self.recent), (time.time() - self.t0) / 60
            self.recent = []
            print(f"step {s} loss {mean:.4f} ({minutes:.1f} min)", flush=True)
            with open(args.out + ".loss.tsv", "a") as log:
                log.write(f"{s}\t{mean:.6f}\t{minutes:.2f}\n")
        if s % args.save_every == 0 or s == args.steps:
            state = {"net": self.net.state_dict(), "ema": self.ema.state_dict(), "opt": self.opt.state_dict(), "step": s}
            torch.save(state, args.out + ".train.pt")
            self.export(self.ema, args.out)

    def done(self):
        print(f"done: {self.args.out} ({(time.time() - self.t0) / 60:.1f} min)")


def export_model(tensors, stage, config, source, path, extra=None):
    """Writes a las-vk model file (EMA weights, config.* metadata, `extra` as more metadata)
    through a temporary file."""
    meta = {"format": "las-vk model", "format_version": "1", "stage": stage, "source": source, "weights": "ema"}
    meta.update(extra or {})
    meta.update({f"config.{k}": str(v) for k, v in config.items()})
    tmp = path + ".partial"
    save_file({k: v.detach().float().contiguous() for k, v in tensors.items()}, tmp, metadata=meta)
    os.replace(tmp, path)
