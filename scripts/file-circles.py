#!/usr/bin/env python3
"""File circles per crate: files of one crate whose `use` lines and paths reach each other in a
loop (test code, binaries and parent/child pairs left out). Run from the checkout: scripts/file-circles.py"""
import re, subprocess, os, sys
from collections import defaultdict
files=[f for f in subprocess.check_output(['git','ls-files','*.rs'],text=True).split()
       if '/src/' in f and not f.endswith('/tests.rs') and '/tests/' not in f and '/bin/' not in f]
crates=defaultdict(dict)
for f in files:
    root,rest=f.split('/src/',1)
    parts=rest[:-3].split('/')
    if parts[-1] in ('mod','lib','main'): parts=parts[:-1]
    crates[root][tuple(parts)]=f
def body(f):
    s=open(f).read()
    m=re.search(r'\n#\[cfg\(test\)\]\s*\n\s*mod \w+\s*\{', s)
    if m: s=s[:m.start()]
    s=re.sub(r'//[^\n]*','',s)
    return s
total=0
for root,mods in sorted(crates.items()):
    g=defaultdict(set)
    for mp,f in mods.items():
        s=body(f)
        isdir = f.endswith(('mod.rs','lib.rs','main.rs'))
        here = mp if isdir else mp[:-1]  # the module whose children are siblings
        paths=set()
        for m in re.finditer(r'\b(crate|super|self)((?:::\w+)+)', s):
            head,tail=m.group(1),m.group(2).split('::')[1:]
            if head=='crate': base=[]
            elif head=='super': base=list(mp[:-1]) if isdir else list(mp[:-1])[:-0 or None]
            else: base=list(mp)
            if head=='super':
                base=list(mp[:-1])
                # chained super::super
                while tail and tail[0]=='super': base=base[:-1]; tail=tail[1:]
            paths.add(tuple(base+tail))
        # grouped use crate::a::{b, c::d}
        for m in re.finditer(r'\buse\s+(crate|super)((?:::\w+)*)::\{([^;]*)\};', s, re.S):
            head=m.group(1); pre=[p for p in m.group(2).split('::') if p]
            base=[] if head=='crate' else list(mp[:-1])
            for item in re.split(r',', re.sub(r'\{[^}]*\}', lambda x: x.group(0).replace(',',' '), m.group(3))):
                item=item.strip().split(' as ')[0]
                if not item: continue
                for sub in re.findall(r'\w+(?:::\w+)*', item)[:1]:
                    paths.add(tuple(base+pre+sub.split('::')))
        for p in paths:
            best=None
            for k in range(len(p),0,-1):
                if p[:k] in mods: best=p[:k]; break
            if best is None or best==mp: continue
            if mp[:len(best)]==best or best[:len(mp)]==mp: continue  # ancestor/descendant
            g[mp].add(best)
    # SCCs (Tarjan)
    idx={}; low={}; st=[]; on=set(); out=[]; c=[0]
    sys.setrecursionlimit(10000)
    def sc(v):
        idx[v]=low[v]=c[0]; c[0]+=1; st.append(v); on.add(v)
        for w in g[v]:
            if w not in idx: sc(w); low[v]=min(low[v],low[w])
            elif w in on: low[v]=min(low[v],idx[w])
        if low[v]==idx[v]:
            comp=[]
            while True:
                w=st.pop(); on.discard(w); comp.append(w)
                if w==v: break
            if len(comp)>1: out.append(comp)
    for v in list(mods):
        if v not in idx: sc(v)
    for comp in out:
        total+=1
        print(f'{root}: '+' <-> '.join(sorted(mods[m].split("/src/",1)[1] for m in comp)))
print(f'circles: {total}')
