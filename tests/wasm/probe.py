# Shows the WebAssembly port behaves like a 32-bit board: ticks wrap at 2**30 and a small-int
# result of 2**30 needs the heap.
import time

import micropython

period = time.ticks_add(0, -1) + 1
x = 1 << 29
allocates = False
micropython.heap_lock()
try:
    y = x + x
except MemoryError:
    allocates = True
micropython.heap_unlock()
print("ticks_period=%d smallint_alloc=%s" % (period, allocates))
