/* Number parsing (see fw_num.h). */
#include "fw_num.h"

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

fw_num_status_t fw_parse_number(const char *s, size_t n, fw_num_t *out)
{
    int too_big = 0;
    out->micro = 0;
    out->whole = 0;
    out->is_integer = 1;
    if (n == 0) return FW_NUM_SYNTAX;
    if (s[0] == '-') { /* a well-formed negative number is a value out of range */
        fw_num_status_t st = n > 1 && s[1] != '-' ? fw_parse_number(s + 1, n - 1, out) : FW_NUM_SYNTAX;
        out->micro = out->whole = 0;
        return st == FW_NUM_SYNTAX ? FW_NUM_SYNTAX : FW_NUM_RANGE;
    }
    if (n > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
        uint64_t v = 0;
        for (size_t i = 2; i < n; i++) {
            int h = hexval(s[i]);
            if (h < 0) return FW_NUM_SYNTAX;
            if (v > FW_NUM_MAX_WHOLE) too_big = 1;
            else v = v * 16 + (uint64_t)h;
        }
        if (too_big || v > FW_NUM_MAX_WHOLE) return FW_NUM_RANGE;
        out->whole = v;
        out->micro = v * 1000000ULL;
        return FW_NUM_OK;
    }
    size_t i = 0;
    uint64_t whole = 0;
    size_t digits = 0;
    for (; i < n && s[i] >= '0' && s[i] <= '9'; i++, digits++) {
        if (whole > FW_NUM_MAX_WHOLE) too_big = 1;
        else whole = whole * 10 + (uint64_t)(s[i] - '0');
    }
    uint64_t frac = 0;
    uint64_t scale = 100000ULL;
    if (i < n && s[i] == '.') {
        out->is_integer = 0;
        i++;
        for (; i < n && s[i] >= '0' && s[i] <= '9'; i++, digits++) {
            frac += (uint64_t)(s[i] - '0') * scale;
            scale /= 10;
        }
    }
    if (i != n || digits == 0) return FW_NUM_SYNTAX;
    if (too_big || whole > FW_NUM_MAX_WHOLE) return FW_NUM_RANGE;
    out->whole = whole;
    out->micro = whole * 1000000ULL + frac;
    return FW_NUM_OK;
}

int fw_token_is(const char *s, size_t n, const char *kw)
{
    size_t i = 0;
    for (; i < n && kw[i]; i++) {
        char c = s[i];
        if (c >= 'a' && c <= 'z') c = (char)(c - 'a' + 'A');
        if (c != kw[i]) return 0;
    }
    return i == n && kw[i] == '\0';
}
