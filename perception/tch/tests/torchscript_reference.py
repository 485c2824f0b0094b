#!/usr/bin/env python3
"""Writes tiny GarNet and KCNet modules with the installed PyTorch, for drape's TorchScript test.

The modules are written here in plain PyTorch from the architecture's description (ResNet18
without avgpool/fc, 1-channel conv1; GarNet head Linear-PReLU-Linear-PReLU-Linear(2); KCNet image
branch Linear-PReLU, shape branch Linear(5)-PReLU, fused Linear-PReLU-Linear(50), log-softmax), with
the parameter names drape uses. Batch-norm statistics are randomised so eval mode matters.

Usage: torchscript_reference.py OUT_DIR WIDTH INPUT HEAD SHAPE_EMBEDDING
Writes garnet.pt / kcnet.pt (traced TorchScript), garnet_state.pt / kcnet_state.pt (state_dicts),
input.bin (float32 [2, 1, S, S]), onehot.bin (float32 [2, 5]), garnet_out.bin, kcnet_out.bin.
"""

import sys

import torch
from torch import nn


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        y = self.bn2(self.conv2(torch.relu(self.bn1(self.conv1(x)))))
        skip = x if self.downsample is None else self.downsample(x)
        return torch.relu(y + skip)


class Backbone(nn.Module):
    def __init__(self, w):
        super().__init__()
        self.conv1 = nn.Conv2d(1, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        cin = w
        for i, m in enumerate([1, 2, 4, 8]):
            cout = w * m
            stride = 1 if i == 0 else 2
            setattr(self, f"layer{i + 1}", nn.Sequential(BasicBlock(cin, cout, stride), BasicBlock(cout, cout, 1)))
            cin = cout

    def forward(self, x):
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(x, 1)


class GarNet(nn.Module):
    def __init__(self, w, s, head):
        super().__init__()
        feats = 8 * w * (s // 32) ** 2
        self.backbone = Backbone(w)
        self.head = nn.Sequential(nn.Linear(feats, head), nn.PReLU(), nn.Linear(head, head), nn.PReLU(), nn.Linear(head, 2))

    def forward(self, x):
        return self.head(self.backbone(x))


class KcNet(nn.Module):
    def __init__(self, w, s, head, emb):
        super().__init__()
        feats = 8 * w * (s // 32) ** 2
        self.backbone = Backbone(w)
        self.image = nn.Sequential(nn.Linear(feats, head), nn.PReLU())
        self.shape = nn.Sequential(nn.Linear(5, emb), nn.PReLU())
        self.fused = nn.Sequential(nn.Linear(head + emb, head + emb), nn.PReLU(), nn.Linear(head + emb, 50))

    def forward(self, x, one_hot):
        z = torch.cat([self.image(self.backbone(x)), self.shape(one_hot)], 1)
        return torch.log_softmax(self.fused(z), -1)


def randomise_bn(m):
    for mod in m.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_mean.uniform_(-0.2, 0.2)
            mod.running_var.uniform_(0.5, 1.5)
            mod.weight.data.uniform_(0.8, 1.2)
            mod.bias.data.uniform_(-0.1, 0.1)


def main(out, w, s, head, emb):
    torch.manual_seed(7)
    x = torch.rand(2, 1, s, s)
    one_hot = torch.zeros(2, 5)
    one_hot[0, 1] = 1.0
    one_hot[1, 3] = 1.0
    x.numpy().tofile(f"{out}/input.bin")
    one_hot.numpy().tofile(f"{out}/onehot.bin")
    with torch.no_grad():
        g = GarNet(w, s, head)
        randomise_bn(g)
        g.eval()
        torch.jit.trace(g, x).save(f"{out}/garnet.pt")
        torch.save(dict(g.state_dict()), f"{out}/garnet_state.pt")
        g(x).numpy().tofile(f"{out}/garnet_out.bin")
        k = KcNet(w, s, head, emb)
        randomise_bn(k)
        k.eval()
        torch.jit.trace(k, (x, one_hot)).save(f"{out}/kcnet.pt")
        torch.save(dict(k.state_dict()), f"{out}/kcnet_state.pt")
        k(x, one_hot).numpy().tofile(f"{out}/kcnet_out.bin")
    print(torch.__version__)


if __name__ == "__main__":
    main(sys.argv[1], *map(int, sys.argv[2:6]))
