# Fake `rp2` for the MicroPython unix port: asm_pio assembles the decorated program into a list of
# instructions (the way the real rp2.asm_pio runs the function body with the assembler's names as its
# globals), and StateMachine EXECUTES that program cycle by cycle in virtual time against the fake pin
# levels, so the real PIO program is what the tests measure. Only the instructions and operands the
# firmware needs are implemented; anything else fails at assembly with a clear error.
import machine
import time

_bootsel = [0]
_M32 = 0xFFFFFFFF


def bootsel_button():
    return _bootsel[0]


def set_bootsel(pressed):
    _bootsel[0] = 1 if pressed else 0


class PIO:
    JOIN_NONE = 0
    JOIN_TX = 1
    JOIN_RX = 2
    SHIFT_LEFT = 0
    SHIFT_RIGHT = 1
    IN_LOW = 0
    IN_HIGH = 1
    OUT_LOW = 2
    OUT_HIGH = 3


class _Program:
    def __init__(self, name, kw):
        self.name = name
        self.kw = kw
        self.instr = []  # tuples, see _Asm
        self.labels = {}
        self.wrap_target = 0
        self.wrap = -1


class _Asm:
    def __init__(self, prog):
        self.p = prog

    def _emit(self, *ins):
        self.p.instr.append(ins)

    def names(self):
        g = {}
        for op in ("x", "y", "null", "isr", "osr", "pins", "pin", "gpio", "x_dec", "y_dec", "not_x", "not_y"):
            g[op] = op
        g["block"] = 1
        g["noblock"] = 0

        def invert(src):
            return ("invert", src)

        def wrap_target():
            self.p.wrap_target = len(self.p.instr)

        def wrap():
            self.p.wrap = len(self.p.instr) - 1

        def label(name):
            self.p.labels[name] = len(self.p.instr)

        def wait(polarity, src, index):
            if src not in ("pin", "gpio"):
                raise NotImplementedError("fake PIO: wait source %r" % (src,))
            self._emit("wait", polarity, src, index)

        def mov(dst, src):
            inv = False
            if isinstance(src, tuple):
                inv = True
                src = src[1]
            if dst not in ("x", "y", "isr") or src not in ("x", "y", "null", "isr"):
                raise NotImplementedError("fake PIO: mov(%r, %r)" % (dst, src))
            self._emit("mov", dst, src, inv)

        def jmp(cond, target=None):
            if target is None:
                cond, target = None, cond
            if cond not in (None, "x_dec", "y_dec", "pin", "not_x", "not_y"):
                raise NotImplementedError("fake PIO: jmp condition %r" % (cond,))
            self._emit("jmp", cond, target)

        def push(block=1):
            self._emit("push", block)

        def set_(dst, value):
            if dst not in ("x", "y"):
                raise NotImplementedError("fake PIO: set(%r, ...)" % (dst,))
            self._emit("set", dst, value & 31)

        def nop():
            self._emit("mov", "y", "y", False)

        for f in (invert, wrap_target, wrap, label, wait, mov, jmp, push, nop):
            g[f.__name__] = f
        g["set"] = set_
        return g


def asm_pio(**kw):
    def dec(f):
        prog = _Program(f.__name__, kw)
        gl = f.__globals__
        saved = dict(gl)
        gl.clear()
        gl.update(_Asm(prog).names())
        try:
            f()
        finally:
            gl.clear()
            gl.update(saved)
        if prog.wrap < 0:
            prog.wrap = len(prog.instr) - 1
        for ins in prog.instr:
            if ins[0] == "jmp" and ins[2] not in prog.labels:
                raise ValueError("fake PIO: unknown label %r" % (ins[2],))
        if len(prog.instr) > 32:
            raise ValueError("fake PIO: program longer than 32 instructions")
        return prog

    return dec


class StateMachine:
    _all = {}

    def __init__(self, id, program=None, freq=-1, in_base=None, jmp_pin=None, **kw):
        if not 0 <= id <= 7:
            raise ValueError("fake StateMachine: id %r is not 0..7" % (id,))
        self.id = id
        self.running = False
        self.prog = None
        StateMachine._all[id] = self
        if program is not None:
            self.init(program, freq=freq, in_base=in_base, jmp_pin=jmp_pin, **kw)

    def init(self, program, freq=-1, in_base=None, jmp_pin=None, **kw):
        if not isinstance(program, _Program):
            raise TypeError("fake StateMachine: program must come from rp2.asm_pio")
        self.prog = program
        self.freq_hz = 125000000 if freq < 0 else freq
        if not 1908 <= self.freq_hz <= 125000000:
            raise ValueError("fake StateMachine: freq %r Hz not reachable from a 125 MHz clock" % (freq,))
        self.in_base = in_base.id() if in_base is not None else None
        self.jmp_pin = jmp_pin.id() if jmp_pin is not None else None
        join = kw.get("fifo_join", program.kw.get("fifo_join", PIO.JOIN_NONE))
        self.rx_cap = 8 if join == PIO.JOIN_RX else 4
        self.rx = []
        self.dropped = 0
        self.pc = 0
        self.x = 0
        self.y = 0
        self.isr = 0
        self.cycle = 0
        self.executed = 0
        if self not in time._devices:
            time.add_device(self)

    def active(self, value=None):
        if value is None:
            return 1 if self.running else 0
        if value and not self.running:
            self.cycle = time.now() * self.freq_hz // 1000000
        self.running = bool(value)
        return None

    def rx_fifo(self):
        return len(self.rx)

    def get(self, buf=None, shift=0):
        if not self.rx:
            raise AssertionError("fake StateMachine: get() on an empty RX FIFO would block forever")
        return self.rx.pop(0) >> shift

    def _pin(self, gpio):
        if gpio is None:
            raise AssertionError("fake StateMachine: the program reads a pin the state machine was not given")
        return machine.level(gpio)

    def _run_until(self, abs_us):
        if not self.running:
            return
        end = abs_us * self.freq_hz // 1000000
        prog = self.prog
        instr = prog.instr
        labels = prog.labels
        while self.cycle < end:
            ins = instr[self.pc]
            op = ins[0]
            nxt = self.pc + 1
            if op == "wait":
                gpio = self.in_base + ins[3] if ins[2] == "pin" else ins[3]
                if self._pin(gpio) != ins[1]:
                    self.cycle = end  # stalled: levels cannot change before the next event
                    return
            elif op == "mov":
                src = ins[2]
                v = 0 if src == "null" else getattr(self, src)
                if ins[3]:
                    v = ~v & _M32
                setattr(self, ins[1], v)
            elif op == "set":
                setattr(self, ins[1], ins[2])
            elif op == "jmp":
                cond = ins[1]
                if cond is None:
                    take = True
                elif cond == "x_dec":
                    take = self.x != 0
                    self.x = (self.x - 1) & _M32
                elif cond == "y_dec":
                    take = self.y != 0
                    self.y = (self.y - 1) & _M32
                elif cond == "not_x":
                    take = self.x == 0
                elif cond == "not_y":
                    take = self.y == 0
                else:
                    take = self._pin(self.jmp_pin) == 1
                if take:
                    nxt = labels[ins[2]]
            elif op == "push":
                if len(self.rx) < self.rx_cap:
                    self.rx.append(self.isr)
                elif ins[1]:
                    raise AssertionError("fake StateMachine: blocking push on a full FIFO (not modelled)")
                else:
                    self.dropped += 1
                self.isr = 0
            if self.pc == prog.wrap and nxt == self.pc + 1:
                nxt = prog.wrap_target
            self.pc = nxt
            self.cycle += 1
            self.executed += 1
