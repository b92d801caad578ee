import re,collections,sys
# copies.py perf-script.txt: share of samples in memcpy/memset/copy_2d_tiled, by the flex function that called them
stacks=open(sys.argv[1]).read().split('\n\n')
tot=0; agg=collections.Counter()
for s in stacks:
    lines=[l.strip() for l in s.strip().split('\n')[1:] if l.strip()]
    if not lines: continue
    tot+=1
    fr=[l.split(' ',1)[1] if ' ' in l else l for l in lines]
    key=next((t for t in ('copy_2d_tiled','memmove','memset','memcpy') if t in fr[0]),None)
    if not key: continue
    ctx=next((f.split('+')[0] for f in fr[1:] if 'burn_flex::' in f and 'copy_2d_tiled' not in f),'?')
    agg[(key,ctx)]+=1
print(tot,'samples')
for k,v in agg.most_common(8): print(f"{100*v/tot:5.1f}% {k[0]:14s} {k[1][-80:]}")
