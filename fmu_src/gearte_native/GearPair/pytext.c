/* Python's text rules for the C messages (see pytext.h). The Unicode facts (which code points are
 * spaces, which ones repr escapes) are this Python's own, generated into pytext_constants.h. */
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pytext.h"
#include "pytext_constants.h"

int pt_utf8_next(const char *s, size_t len, size_t *i, uint32_t *cp) {
    const unsigned char *u = (const unsigned char *)s + *i;
    size_t left = len - *i, need, k;
    uint32_t c, min;
    if (u[0] < 0x80) {
        *cp = u[0];
        (*i)++;
        return 1;
    }
    if ((u[0] & 0xE0) == 0xC0) {
        need = 1, c = u[0] & 0x1Fu, min = 0x80;
    } else if ((u[0] & 0xF0) == 0xE0) {
        need = 2, c = u[0] & 0x0Fu, min = 0x800;
    } else if ((u[0] & 0xF8) == 0xF0) {
        need = 3, c = u[0] & 0x07u, min = 0x10000;
    } else {
        goto bad;
    }
    if (left < need + 1) goto bad;
    for (k = 1; k <= need; k++) {
        if ((u[k] & 0xC0) != 0x80) goto bad;
        c = (c << 6) | (u[k] & 0x3Fu);
    }
    if (c < min || c > 0x10FFFF || (c >= 0xD800 && c <= 0xDFFF)) goto bad;
    *cp = c;
    *i += need + 1;
    return 1;
bad: /* surrogateescape */
    *cp = 0xDC00u + u[0];
    (*i)++;
    return 0;
}

size_t pt_utf8_decode(const char *s, size_t len, uint32_t *cp, int *valid) {
    size_t i = 0, n = 0;
    int ok = 1;
    while (i < len) ok &= pt_utf8_next(s, len, &i, &cp[n++]);
    if (valid) *valid = ok;
    return n;
}

static size_t utf8_bytes(uint32_t c, unsigned char *b) {
    if (c >= 0xDC80 && c <= 0xDCFF) { /* an escaped byte: itself */
        b[0] = (unsigned char)(c - 0xDC00);
        return 1;
    }
    if (c < 0x80) {
        b[0] = (unsigned char)c;
        return 1;
    }
    if (c < 0x800) {
        b[0] = (unsigned char)(0xC0 | (c >> 6));
        b[1] = (unsigned char)(0x80 | (c & 0x3F));
        return 2;
    }
    if (c < 0x10000) {
        b[0] = (unsigned char)(0xE0 | (c >> 12));
        b[1] = (unsigned char)(0x80 | ((c >> 6) & 0x3F));
        b[2] = (unsigned char)(0x80 | (c & 0x3F));
        return 3;
    }
    b[0] = (unsigned char)(0xF0 | (c >> 18));
    b[1] = (unsigned char)(0x80 | ((c >> 12) & 0x3F));
    b[2] = (unsigned char)(0x80 | ((c >> 6) & 0x3F));
    b[3] = (unsigned char)(0x80 | (c & 0x3F));
    return 4;
}

size_t pt_utf8_encode(const uint32_t *cp, size_t ncp, char *out, size_t n) {
    size_t i, k = 0, m;
    unsigned char b[4];
    if (n == 0) return 0;
    for (i = 0; i < ncp; i++) {
        m = utf8_bytes(cp[i], b);
        if (k + m + 1 > n) break;
        memcpy(out + k, b, m);
        k += m;
    }
    out[k] = '\0';
    return k;
}

int pt_isspace(uint32_t c) {
    int i;
    for (i = 0; i < PT_N_SPACES; i++)
        if (PT_SPACES[i] == c) return 1;
    return 0;
}

int pt_isprintable(uint32_t c) {
    int lo = 0, hi = PT_N_UNPRINTABLE - 1;
    if (c < 0x80) return c >= 0x20 && c < 0x7F;
    while (lo <= hi) { /* the range holding c, if any */
        int mid = (lo + hi) / 2;
        if (c < PT_UNPRINTABLE[mid][0])
            hi = mid - 1;
        else if (c > PT_UNPRINTABLE[mid][1])
            lo = mid + 1;
        else
            return 0;
    }
    return 1;
}

/* repr's text of one code point inside quotes q: into e (at most 10 code points), its length */
static size_t repr_char(uint32_t c, uint32_t q, uint32_t *e) {
    static const char hex[] = "0123456789abcdef";
    size_t k = 0;
    int digits, d;
    if (c == q || c == '\\') {
        e[0] = '\\';
        e[1] = c;
        return 2;
    }
    if (c == '\t' || c == '\n' || c == '\r') {
        e[0] = '\\';
        e[1] = c == '\t' ? 't' : (c == '\n' ? 'n' : 'r');
        return 2;
    }
    if (pt_isprintable(c)) {
        e[0] = c;
        return 1;
    }
    e[k++] = '\\';
    if (c <= 0xFF) {
        e[k++] = 'x';
        digits = 2;
    } else if (c <= 0xFFFF) {
        e[k++] = 'u';
        digits = 4;
    } else {
        e[k++] = 'U';
        digits = 8;
    }
    for (d = digits - 1; d >= 0; d--) e[k++] = (uint32_t)hex[(c >> (4 * d)) & 0xF];
    return k;
}

static uint32_t repr_quote(const uint32_t *cp, size_t ncp) {
    size_t i;
    int has1 = 0, has2 = 0;
    for (i = 0; i < ncp; i++) {
        has1 |= cp[i] == '\'';
        has2 |= cp[i] == '"';
    }
    return (has1 && !has2) ? '"' : '\'';
}

size_t pt_repr_cp(const uint32_t *cp, size_t ncp, uint32_t *out, size_t cap) {
    uint32_t q = repr_quote(cp, ncp), e[10];
    size_t i, k = 0, m, j;
#define PUTC(ch) do { if (k < cap) out[k] = (ch); k++; } while (0)
    PUTC(q);
    for (i = 0; i < ncp; i++) {
        m = repr_char(cp[i], q, e);
        for (j = 0; j < m; j++) PUTC(e[j]);
    }
    PUTC(q);
#undef PUTC
    return k;
}

void pt_str_repr(const char *s, size_t len, char *out, size_t n) {
    size_t i = 0, k = 0, m, j, b;
    uint32_t q, e[10], c;
    unsigned char bytes[4];
    int has1 = 0, has2 = 0, cut = 0;
    if (n == 0) return;
    has1 = memchr(s, '\'', len) != NULL;
    has2 = memchr(s, '"', len) != NULL;
    q = (has1 && !has2) ? '"' : '\'';
    if (n == 1) {
        out[0] = '\0';
        return;
    }
    out[k++] = (char)q;
    while (i < len && !cut) {
        pt_utf8_next(s, len, &i, &c);
        m = repr_char(c, q, e);
        for (j = 0; j < m && !cut; j++) {
            b = utf8_bytes(e[j], bytes);
            if (k + b + 1 > n) {
                cut = 1;
                break;
            }
            memcpy(out + k, bytes, b);
            k += b;
        }
    }
    if (!cut && k + 2 <= n)
        out[k++] = (char)q;
    else
        cut = 1;
    out[k] = '\0';
    if (cut && n > 4) { /* cut at the buffer: say so (Python's message would go on) */
        k = k < n - 4 ? k : n - 4;
        while (k > 0 && ((unsigned char)out[k] & 0xC0) == 0x80) k--; /* not inside a character */
        out[k] = out[k + 1] = out[k + 2] = '.';
        out[k + 3] = '\0';
    }
}

void pt_echo_cp(const uint32_t *cp, size_t ncp, size_t limit, char *out, size_t n) {
    uint32_t buf[10 * 128 + 2];
    size_t r, k;
    char tail[48];
    if (limit > 128) limit = 128; /* (the buffer's bound; ECHO_CHARS is 80) */
    if (ncp > limit) {           /* f"{text[:limit]!r}... ({len(text)} characters)" */
        r = pt_repr_cp(cp, limit, buf, sizeof buf / sizeof buf[0]);
        snprintf(tail, sizeof tail, "... (%lu characters)", (unsigned long)ncp);
    } else {
        r = pt_repr_cp(cp, ncp, buf, sizeof buf / sizeof buf[0]);
        tail[0] = '\0';
        if (r > limit + 2) { /* f"{r[:limit]}... ({len(r)} characters)" */
            snprintf(tail, sizeof tail, "... (%lu characters)", (unsigned long)r);
            r = limit;
        }
    }
    k = pt_utf8_encode(buf, r, out, n);
    snprintf(out + k, n - k, "%s", tail);
}

void pt_echo_text(const char *s, size_t len, size_t limit, char *out, size_t n) {
    uint32_t cp[129];
    size_t i = 0, ncp = 0;
    uint32_t c;
    if (limit > 128) limit = 128;
    while (i < len) { /* the first limit + 1 characters kept, all counted */
        pt_utf8_next(s, len, &i, &c);
        if (ncp <= limit) cp[ncp] = c;
        ncp++;
    }
    if (ncp > limit) { /* only the first limit are printed */
        uint32_t buf[10 * 128 + 2];
        char tail[48];
        size_t r = pt_repr_cp(cp, limit, buf, sizeof buf / sizeof buf[0]), k;
        snprintf(tail, sizeof tail, "... (%lu characters)", (unsigned long)ncp);
        k = pt_utf8_encode(buf, r, out, n);
        snprintf(out + k, n - k, "%s", tail);
        return;
    }
    pt_echo_cp(cp, ncp, limit, out, n);
}

/* ---- numbers --------------------------------------------------------------------------------------- */
static int finite(double x) { return x - x == 0.0; }

/* the decimal digits (no trailing zeros beyond the first) and exponent of x rounded to p digits */
static int e_digits(double x, int p, char *digits, int *exp10) {
    char buf[48];
    const char *c;
    int nd = 0;
    snprintf(buf, sizeof buf, "%.*e", p - 1, x);
    for (c = buf; *c && *c != 'e' && *c != 'E'; c++)
        if (*c >= '0' && *c <= '9') digits[nd++] = *c;
    digits[nd] = '\0';
    *exp10 = *c ? atoi(c + 1) : 0;
    return nd;
}

double pt_strtod_ascii(const char *ascii) {
    const char *dp = localeconv()->decimal_point;
    char *copy, *c;
    double v;
    if (dp == NULL || strcmp(dp, ".") == 0 || strchr(ascii, '.') == NULL || strlen(dp) != 1) return strtod(ascii, NULL);
    copy = (char *)malloc(strlen(ascii) + 1);
    if (copy == NULL) return strtod(ascii, NULL);
    strcpy(copy, ascii);
    for (c = copy; *c; c++)
        if (*c == '.') *c = dp[0];
    v = strtod(copy, NULL);
    free(copy);
    return v;
}

void pt_float_repr(double x, char *out, size_t n) {
    char buf[40], digits[24];
    int p, exp10 = 0, nd = 0, i;
    if (x != x) {
        snprintf(out, n, "nan");
        return;
    }
    if (!finite(x)) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    if (x == 0.0) {
        snprintf(out, n, signbit(x) ? "-0.0" : "0.0");
        return;
    }
    for (p = 1; p <= 17; p++) { /* the shortest round-tripping digits, as repr */
        snprintf(buf, sizeof buf, "%.*e", p - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    nd = e_digits(x, p > 17 ? 17 : p, digits, &exp10);
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    digits[nd] = '\0';
    {
        char txt[64];
        size_t k = 0;
        if (x < 0) txt[k++] = '-';
        if (exp10 >= -4 && exp10 < 16) { /* fixed notation, at least one digit after the point */
            if (exp10 < 0) {
                txt[k++] = '0';
                txt[k++] = '.';
                for (i = 0; i < -exp10 - 1; i++) txt[k++] = '0';
                for (i = 0; i < nd; i++) txt[k++] = digits[i];
            } else {
                for (i = 0; i <= exp10; i++) txt[k++] = i < nd ? digits[i] : '0';
                txt[k++] = '.';
                if (nd > exp10 + 1)
                    for (i = exp10 + 1; i < nd; i++) txt[k++] = digits[i];
                else
                    txt[k++] = '0';
            }
            txt[k] = '\0';
        } else { /* d[.ddd]e+XX */
            txt[k++] = digits[0];
            if (nd > 1) {
                txt[k++] = '.';
                for (i = 1; i < nd; i++) txt[k++] = digits[i];
            }
            snprintf(txt + k, sizeof txt - k, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
        }
        snprintf(out, n, "%s", txt);
    }
}

void pt_format_g(double x, int precision, char *out, size_t n) {
    char digits[48], txt[80];
    int exp10, nd, i, p = precision < 1 ? 1 : (precision > 40 ? 40 : precision);
    size_t k = 0;
    if (x != x) {
        snprintf(out, n, "nan");
        return;
    }
    if (!finite(x)) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    if (signbit(x)) txt[k++] = '-';
    if (x == 0.0) {
        txt[k++] = '0';
        txt[k] = '\0';
        snprintf(out, n, "%s", txt);
        return;
    }
    nd = e_digits(fabs(x), p, digits, &exp10);
    while (nd > 1 && digits[nd - 1] == '0') nd--; /* insignificant trailing zeros removed */
    if (exp10 >= -4 && exp10 < p) {
        if (exp10 < 0) {
            txt[k++] = '0';
            txt[k++] = '.';
            for (i = 0; i < -exp10 - 1; i++) txt[k++] = '0';
            for (i = 0; i < nd; i++) txt[k++] = digits[i];
        } else {
            for (i = 0; i <= exp10; i++) txt[k++] = i < nd ? digits[i] : '0';
            if (nd > exp10 + 1) {
                txt[k++] = '.';
                for (i = exp10 + 1; i < nd; i++) txt[k++] = digits[i];
            }
        }
        txt[k] = '\0';
    } else {
        txt[k++] = digits[0];
        if (nd > 1) {
            txt[k++] = '.';
            for (i = 1; i < nd; i++) txt[k++] = digits[i];
        }
        snprintf(txt + k, sizeof txt - k, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    }
    snprintf(out, n, "%s", txt);
}
