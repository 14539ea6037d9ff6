"""The pieces every C++ driver of a Verilated module is written from.

Both engines' drivers -- the stream harness of one unit
(:mod:`hshade.sim.engines.verilator`) and the shading module's driver
(:mod:`hshade.sim.engines.verilator_shader`) -- start with :data:`CPP_PRELUDE` and
name and load ports with these helpers, so the two agree on Verilator's
member names, on how a wide port is split into 32-bit words and on the
stall generator's draws.
"""


__all__ = ["CPP_PRELUDE", "cpp_name", "words_of", "cpp_setter", "cpp_hex_writer"]


#: The includes, the stall generator (xorshift64*, 16-bit draws; mirrored by
#: :class:`hshade.sim.engines.shader_sim.Xorshift`) and the hex-line parser that every
#: C++ driver starts with.
CPP_PRELUDE = r"""#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include "Vtop.h"
#include "verilated.h"

static uint64_t rng_state;
static uint32_t rnd16() {            // xorshift64*, top 16 bits
  rng_state ^= rng_state >> 12; rng_state ^= rng_state << 25; rng_state ^= rng_state >> 27;
  return (uint32_t)((rng_state * 2685821657736338717ULL) >> 48);
}

static std::vector<uint32_t> parse(const char* hex, int n) {
  std::vector<uint32_t> w(n, 0);
  int len = (int)std::strlen(hex);
  for (int k = 0; k < n && len > 0; k++) {
    int start = len > 8 ? len - 8 : 0;
    w[k] = (uint32_t)std::strtoul(std::string(hex + start, len - start).c_str(), nullptr, 16);
    len = start;
  }
  return w;
}

"""


def cpp_name(name):
    """Verilator's C++ member name of a port: ``__`` is escaped as ``___05F``."""
    return name.replace("__", "___05F")


def words_of(width):
    """The 32-bit words of a ``width``-bit port (Verilator's ``VlWide`` size
    for a port wider than 64 bits)."""
    return (width + 31) // 32


def cpp_setter(name, width):
    """C++ that loads port ``name`` from the 32-bit words ``w`` (a
    ``std::vector<uint32_t>`` of at least two words, as :data:`CPP_PRELUDE`'s
    ``parse`` returns)."""
    name = cpp_name(name)
    if width > 64:
        return "".join(f"    top->{name}[{k}] = w[{k}];\n" for k in range(words_of(width)))
    return f"    top->{name} = (uint64_t)w[0] | ((uint64_t)w[1] << 32);\n"


def cpp_hex_writer(name, width, write):
    """C++ that writes port ``name`` in hex, most significant word first:
    ``write(expression, digits)`` is the statement for one part (a port
    wider than 64 bits is Verilator's array of 32-bit words, 8 digits
    each; a narrower one is one integer)."""
    name = cpp_name(name)
    if width > 64:
        return "".join(write(f"top->{name}[{k}]", 8) for k in reversed(range(words_of(width))))
    return write(f"top->{name}", (width + 3) // 4)
