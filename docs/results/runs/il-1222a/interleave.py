import json,sys,re,statistics as st
# interleave.py RUNID: clean periods' update ms and rate vs the benches taken while the run was frozen
id=sys.argv[1]
fr=[]; bf=[]; bfresh=[]
for l in open(f'runs/exp/{id}-freeze.log'):
    p=l.split(None,2)
    if len(p)<3: continue
    fr.append((float(p[0]),float(p[1])))
    m=re.search(r'([\d.]+) ms median', p[2]); f=re.search(r'second thread ([\d.]+) ms median', p[2])
    if m: bf.append(float(m.group(1)))
    if f: bfresh.append(float(f.group(1)))
# the freeze's own length: the learner's time_s estimate at t0 is before the freeze
lrn=[json.loads(l) for l in open(f'runs/{id}/metrics.jsonl') if '"kind":"learner"' in l]
clean=[]
for r in lrn:
    t=r['wall']['time_s']; a=t-5.5
    if t<60: continue
    if any(a<e+0.5 and t>s-0.5 for s,e in fr): continue
    clean.append(r)
um=[r['wall']['update_ms'] for r in clean]; ups=[r['wall']['updates_per_s'] for r in clean]
print(f"{len(clean)} clean periods: update {st.mean(um):.2f} ms (median {st.median(um):.2f}), {st.mean(ups):.1f} updates/s")
print(f"{len(bf)} benches while frozen: fixed {st.mean(bf):.2f} ms mean of medians (median {st.median(bf):.2f}); fresh {st.mean(bfresh):.2f} ({st.median(bfresh):.2f})")
print(f"share of updates/s against 1000/bench: {st.mean(ups)/(1000/st.mean(bf)):.3f}; update alone: {st.mean(bf)/st.mean(um):.3f}")
print("freezes (s):", [round(e-s,2) for s,e in fr][:5])
keys=['update','data_wait','priorities','weights','checkpoints','records']
sh={k:st.mean(r['wall']['spent'][k] for r in clean) for k in keys}
print("clean periods' shares:", "  ".join(f"{k} {100*v:.1f}%" for k,v in sh.items()), f" other {100*(1-sum(sh.values())):.1f}%")
