/* ThrustTube HIL protocol v1 and v2: packing and validation (see hil_protocol.h, docs/hil.md). */
#include "hil_protocol.h"

#include "hil_sha256.h"

#include <math.h>
#include <string.h>


static const char *const REASON_NAMES[HIL_REASONS] = {
    "truncated", "bad_magic", "bad_version", "bad_length", "bad_checksum", "bad_type", "non_finite",
    "bad_mac", "session", "duplicate", "out_of_order", "stale"};

const char *hil_reason_name(int reason) {
    return reason >= 0 && reason < HIL_REASONS ? REASON_NAMES[reason] : "ok";
}

uint32_t hil_crc32(const unsigned char *data, size_t n) {
    /* reflected polynomial 0xEDB88320, four bits at a time */
    static const uint32_t nibble[16] = {
        0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u, 0x4DB26158u, 0x5005713Cu,
        0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu, 0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};
    uint32_t crc = 0xFFFFFFFFu;
    size_t i;
    for (i = 0; i < n; i++) {
        crc ^= data[i];
        crc = (crc >> 4) ^ nibble[crc & 15u];
        crc = (crc >> 4) ^ nibble[crc & 15u];
    }
    return crc ^ 0xFFFFFFFFu;
}

/* little-endian fields, whatever the host's byte order */
static void put_u16(unsigned char *p, unsigned v) { p[0] = (unsigned char)v; p[1] = (unsigned char)(v >> 8); }
static void put_u32(unsigned char *p, uint32_t v) {
    int i;
    for (i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static void put_f64(unsigned char *p, double x) {
    uint64_t v;
    int i;
    memcpy(&v, &x, 8);
    for (i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static unsigned get_u16(const unsigned char *p) { return (unsigned)p[0] | ((unsigned)p[1] << 8); }
static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static double get_f64(const unsigned char *p) {
    uint64_t v = 0;
    double x;
    int i;
    for (i = 7; i >= 0; i--) v = (v << 8) | p[i];
    memcpy(&x, &v, 8);
    return x;
}

static void put_header(unsigned char *p, int version, int type, unsigned size, uint32_t session, uint32_t seq) {
    memcpy(p, HIL_MAGIC, 4);
    p[4] = (unsigned char)version;
    p[5] = (unsigned char)type;
    put_u16(p + 6, size);
    put_u32(p + 8, session);
    put_u32(p + 12, seq);
}

/* The CRC-32 (key NULL) or the truncated HMAC tag (key) of out[0..n) after it; the whole size. */
static size_t seal(unsigned char *out, size_t n, const unsigned char *key, size_t key_len) {
    if (!key) {
        put_u32(out + n, hil_crc32(out, n));
        return n + 4;
    } else {
        unsigned char mac[HIL_SHA256_SIZE];
        hil_hmac_sha256(key, key_len, out, n, mac);
        memcpy(out + n, mac, HIL_TAG_SIZE);
        return n + HIL_TAG_SIZE;
    }
}

size_t hil_pack_command_key(const HilCommand *c, const unsigned char *key, size_t key_len,
                            unsigned char out[HIL_MAX_DATAGRAM]) {
    put_header(out, key ? HIL_VERSION_AUTH : HIL_VERSION, HIL_TYPE_COMMAND,
               key ? HIL_COMMAND_SIZE_V2 : HIL_COMMAND_SIZE, c->session, c->seq);
    put_f64(out + 16, c->t);
    put_f64(out + 24, c->u1);
    put_f64(out + 32, c->u2);
    put_u32(out + 40, c->flags);
    return seal(out, 44, key, key_len);
}

size_t hil_pack_state_key(const HilState *s, const unsigned char *key, size_t key_len,
                          unsigned char out[HIL_MAX_DATAGRAM]) {
    const double v[7] = {s->device_time, s->x1, s->v1, s->x2, s->v2, s->f1, s->f2};
    int i;
    put_header(out, key ? HIL_VERSION_AUTH : HIL_VERSION, HIL_TYPE_STATE, key ? HIL_STATE_SIZE_V2 : HIL_STATE_SIZE,
               s->session, s->seq);
    for (i = 0; i < 7; i++) put_f64(out + 16 + 8 * i, v[i]);
    put_u32(out + 72, s->status);
    put_u32(out + 76, s->rejected);
    return seal(out, 80, key, key_len);
}

void hil_pack_command(const HilCommand *c, unsigned char out[HIL_COMMAND_SIZE]) {
    unsigned char buf[HIL_MAX_DATAGRAM];
    memcpy(out, buf, hil_pack_command_key(c, NULL, 0, buf));
}

void hil_pack_state(const HilState *s, unsigned char out[HIL_STATE_SIZE]) {
    unsigned char buf[HIL_MAX_DATAGRAM];
    memcpy(out, buf, hil_pack_state_key(s, NULL, 0, buf));
}

static size_t size_of_type(int type, int version) {
    if (version == HIL_VERSION_AUTH)
        return type == HIL_TYPE_COMMAND ? HIL_COMMAND_SIZE_V2 : type == HIL_TYPE_STATE ? HIL_STATE_SIZE_V2 : 0;
    return type == HIL_TYPE_COMMAND ? HIL_COMMAND_SIZE : type == HIL_TYPE_STATE ? HIL_STATE_SIZE : 0;
}

/* Compare in time independent of where the first difference is (hmac.compare_digest). */
static int same_tag(const unsigned char *a, const unsigned char *b) {
    unsigned diff = 0;
    int i;
    for (i = 0; i < HIL_TAG_SIZE; i++) diff |= (unsigned)(a[i] ^ b[i]);
    return diff == 0;
}

int hil_parse(const unsigned char *data, size_t n, int expected_type, HilCommand *cmd, HilState *state) {
    return hil_parse_key(data, n, expected_type, NULL, 0, cmd, state);
}

int hil_parse_key(const unsigned char *data, size_t n, int expected_type, const unsigned char *key, size_t key_len,
                  HilCommand *cmd, HilState *state) {
    size_t length, typed;
    int type, speaks = key ? HIL_VERSION_AUTH : HIL_VERSION;
    if (n < HIL_HEADER_SIZE) /* "truncated" only if it starts like ours */
        return n > 0 && memcmp(data, HIL_MAGIC, n < 4 ? n : 4) == 0 ? HIL_TRUNCATED : HIL_BAD_MAGIC;
    if (memcmp(data, HIL_MAGIC, 4) != 0) return HIL_BAD_MAGIC;
    if (data[4] != speaks) return HIL_BAD_VERSION;
    length = get_u16(data + 6);
    if (length != n) return n < length ? HIL_TRUNCATED : HIL_BAD_LENGTH;
    type = data[5];
    typed = size_of_type(type, speaks);
    if (typed != n) return typed ? HIL_BAD_LENGTH : HIL_BAD_TYPE;
    if (!key) {
        if (hil_crc32(data, n - 4) != get_u32(data + n - 4)) return HIL_BAD_CHECKSUM;
    } else {
        unsigned char mac[HIL_SHA256_SIZE];
        hil_hmac_sha256(key, key_len, data, n - HIL_TAG_SIZE, mac);
        if (!same_tag(mac, data + n - HIL_TAG_SIZE)) return HIL_BAD_MAC;
    }
    if (type != expected_type) return HIL_BAD_TYPE;
    if (type == HIL_TYPE_COMMAND) {
        HilCommand c;
        c.session = get_u32(data + 8);
        c.seq = get_u32(data + 12);
        c.t = get_f64(data + 16);
        c.u1 = get_f64(data + 24);
        c.u2 = get_f64(data + 32);
        c.flags = get_u32(data + 40);
        if (!isfinite(c.t) || !isfinite(c.u1) || !isfinite(c.u2)) return HIL_NON_FINITE;
        if (cmd) *cmd = c;
    } else {
        HilState s;
        double *v[7];
        int i;
        v[0] = &s.device_time; v[1] = &s.x1; v[2] = &s.v1; v[3] = &s.x2; v[4] = &s.v2; v[5] = &s.f1; v[6] = &s.f2;
        s.session = get_u32(data + 8);
        s.seq = get_u32(data + 12);
        for (i = 0; i < 7; i++) {
            *v[i] = get_f64(data + 16 + 8 * i);
            if (!isfinite(*v[i])) return HIL_NON_FINITE;
        }
        s.status = get_u32(data + 72);
        s.rejected = get_u32(data + 76);
        if (state) *state = s;
    }
    return HIL_OK;
}

unsigned long hil_total_rejected(const HilCounters *c) {
    unsigned long total = 0;
    int i;
    for (i = 0; i < HIL_REASONS; i++) total += c->rejected[i];
    return total;
}
