/* Golden vectors: reads the text form of vectors.json that the Python test writes:
 *   crc <ascii> <hex crc>        cobs <raw hex> <encoded hex>
 *   msg <frame hex> <canonical>  bad <frame hex> <reason>
 * Usage: test_codec VECTORS.txt */
#include <stdlib.h>
#include <string.h>

#include "../fp_format.h"
#include "../fp_proto.h"
#include "check.h"

static size_t unhex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[1] && n < cap) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1) break;
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

static void tohex(const uint8_t *p, size_t n, char *out)
{
    size_t i;
    for (i = 0; i < n; i++) sprintf(out + 2 * i, "%02x", p[i]);
    out[2 * n] = 0;
}

static void check_msg(const char *hex, const char *text)
{
    uint8_t frame[600], again[FP_MAX_FRAME];
    char buf[400], hex2[2 * FP_MAX_FRAME + 1];
    size_t n = unhex(hex, frame, sizeof frame), n2 = 0, i;
    fp_msg m, s;
    fp_rx rx;
    int rc = fp_decode(frame, n - 1, &m), got = 0;
    CHECK(rc == FP_OK, "%s: decode -> %s", text, fp_result_name(rc));
    if (rc != FP_OK) return;
    CHECK(fp_format(&m, buf, sizeof buf) > 0 && strcmp(buf, text) == 0, "decoded '%s', want '%s'", buf, text);
    rc = fp_encode(&m, again, sizeof again, &n2);
    tohex(again, n2, hex2);
    CHECK(rc == FP_OK && strcmp(hex2, hex) == 0, "%s: encodes to %s, want %s", text, hex2, hex);
    /* streaming: garbage without a delimiter runs into the next frame, which is lost; the one after decodes */
    fp_rx_init(&rx);
    fp_rx_byte(&rx, 0x42, &s);
    fp_rx_byte(&rx, 0x17, &s);
    for (i = 0; i < n; i++) got += fp_rx_byte(&rx, frame[i], &s) == 1;
    CHECK(got == 0 && rx.errors == 1, "%s: garbage + frame gave %d messages, %u errors", text, got, rx.errors);
    for (i = 0; i < n; i++) got += fp_rx_byte(&rx, frame[i], &s) == 1;
    CHECK(got == 1 && fp_format(&s, buf, sizeof buf) > 0 && strcmp(buf, text) == 0, "%s: no resync", text);
}

static void check_bad(const char *hex, const char *reason)
{
    uint8_t frame[600];
    size_t n = unhex(hex, frame, sizeof frame);
    fp_msg m;
    int rc = fp_decode(frame, n - 1, &m);
    CHECK(strcmp(fp_result_name(rc), reason) == 0, "frame %s: %s, want %s", hex, fp_result_name(rc), reason);
}

static void check_cobs(const char *raw_hex, const char *enc_hex)
{
    static uint8_t raw[600], enc[700], out[700];
    static char hex[1400];
    size_t nr = unhex(raw_hex, raw, sizeof raw), ne, nd = 0;
    int rc;
    ne = fp_cobs_encode(raw, nr, enc);
    tohex(enc, ne, hex);
    CHECK(strcmp(hex, enc_hex) == 0, "cobs(%.16s...) = %.24s..., want %.24s...", raw_hex, hex, enc_hex);
    rc = fp_cobs_decode(enc, ne, out, sizeof out, &nd);
    CHECK(rc == FP_OK && nd == nr && memcmp(out, raw, nr) == 0, "cobs decode of %.16s... failed", enc_hex);
}

int main(int argc, char **argv)
{
    static char line[4096];
    FILE *f;
    int msgs = 0;
    if (argc != 2) {
        fprintf(stderr, "usage: %s VECTORS.txt\n", argv[0]);
        return 2;
    }
    f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    while (fgets(line, sizeof line, f)) {
        char *kind = strtok(line, " \n"), *a = strtok(NULL, " \n"), *rest = strtok(NULL, "\n");
        if (!kind || !a) continue;
        if (strcmp(kind, "crc") == 0) {
            unsigned want = (unsigned)strtoul(rest, NULL, 16);
            unsigned got = fp_crc16((const uint8_t *)a, strlen(a), 0xFFFF);
            CHECK(got == want, "crc16(%s) = %04x, want %04x", a, got, want);
        } else if (strcmp(kind, "cobs") == 0) {
            check_cobs(a, rest);
        } else if (strcmp(kind, "msg") == 0) {
            check_msg(a, rest);
            msgs++;
        } else if (strcmp(kind, "bad") == 0) {
            check_bad(a, rest);
        }
    }
    fclose(f);
    CHECK(msgs > 0, "no messages in %s", argv[1]);
    printf("messages: %d\n", msgs);
    return check_done("test_codec");
}
