# MicroPython-side runner: `micropython run_case.py MODULE CASE` runs one case function and prints a
# verdict line that tests/firmware/test_firmware_micropython.py parses. Every case runs in a fresh
# interpreter, so the fake hardware starts clean.
import sys

module_name = sys.argv[1]
case_name = sys.argv[2]
module = __import__(module_name)
case = getattr(module, case_name)
try:
    case()
except BaseException as e:  # also the fake watchdog's reset, which is not an Exception
    print("MPCASE FAIL", case_name)
    sys.print_exception(e)
    sys.exit(1)
print("MPCASE PASS", case_name)
