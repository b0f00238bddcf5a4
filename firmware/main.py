# Board entry point: make flash copies this to the board's root, where MicroPython runs it at
# boot.  Everything else lives in firmware/ and shared/.
from firmware.app import main

main()
