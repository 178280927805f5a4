/* Python's text rules that the C messages reproduce (shared by faults.c and housing.c): UTF-8 decoding
 * (invalid bytes as Python's surrogateescape gives them, U+DC80 + byte), str.isspace and
 * str.isprintable (from this Python's Unicode database: pytext_constants.h, generated), repr of a str
 * and of a float, format(x, '.<p>g'). No FMI here. */
#ifndef GEARTE_PYTEXT_H
#define GEARTE_PYTEXT_H

#include <stddef.h>
#include <stdint.h>

/* the code point starting at s[*i] (len bytes in all); advances *i. Returns 1, or 0 for an invalid
 * sequence (not UTF-8, overlong, a surrogate, beyond U+10FFFF): then one byte is read and *cp = 0xDC00 + it */
int pt_utf8_next(const char *s, size_t len, size_t *i, uint32_t *cp);
/* the text decoded into cp (room for len code points); its number of code points. *valid = 0 if any
 * sequence was invalid (may be NULL) */
size_t pt_utf8_decode(const char *s, size_t len, uint32_t *cp, int *valid);
/* code points as UTF-8 (surrogates U+DC80..U+DCFF back to their byte); writes at most n - 1 bytes and
 * a NUL, never a part of a character; returns the bytes written */
size_t pt_utf8_encode(const uint32_t *cp, size_t ncp, char *out, size_t n);

/* str.isspace / str.isprintable of one code point */
int pt_isspace(uint32_t c);
int pt_isprintable(uint32_t c);

/* repr(text) of code points: up to cap code points into out; returns the whole repr's length */
size_t pt_repr_cp(const uint32_t *cp, size_t ncp, uint32_t *out, size_t cap);
/* repr of a UTF-8 text, as UTF-8 into out; a repr longer than n - 1 bytes is cut there and marked
 * "..." (then the message is not Python's: it would go on) */
void pt_str_repr(const char *s, size_t len, char *out, size_t n);
/* gearte_physics.housing.echo_text(text, limit) of code points / of a UTF-8 text: the repr, or for a
 * long text the repr of its first limit characters then "... (<n> characters)" */
void pt_echo_cp(const uint32_t *cp, size_t ncp, size_t limit, char *out, size_t n);
void pt_echo_text(const char *s, size_t len, size_t limit, char *out, size_t n);

/* float(text) of an ASCII decimal text (strtod whatever the C locale's decimal point) */
double pt_strtod_ascii(const char *ascii);
/* repr(float(x)): the shortest text that reads back to x */
void pt_float_repr(double x, char *out, size_t n);
/* format(x, f".{precision}g") (precision >= 1; format(x, "g") is precision 6); the digits come from
 * printf's %.*e, the exponent is printed here (two digits at least, whatever the C library does) */
void pt_format_g(double x, int precision, char *out, size_t n);

#endif
