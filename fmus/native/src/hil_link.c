/* The adapter's UDP link to the device (see hil_link.h); mirrors fmus/hil/protocol.py DeviceLink. */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L
#if defined(__APPLE__)
#define _DARWIN_C_SOURCE
#endif
#endif

#include "hil_link.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#ifdef _WIN32
#include <winsock2.h>
#include <ws2tcpip.h>
#include <windows.h>
#include <errno.h>
#define CLOSE_SOCKET closesocket
#define LAST_ERROR WSAGetLastError()
#define WOULD_BLOCK(e) ((e) == WSAEWOULDBLOCK)
#define REFUSED(e) ((e) == WSAECONNRESET || (e) == WSAECONNREFUSED) /* ICMP port unreachable */
typedef int socklen_t;
#else
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>
#define CLOSE_SOCKET close
#define LAST_ERROR errno
#define WOULD_BLOCK(e) ((e) == EAGAIN || (e) == EWOULDBLOCK || (e) == EINTR)
#define REFUSED(e) ((e) == ECONNREFUSED)
#endif

double hil_monotonic(void) {
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

static void system_error(char *msg, size_t size, const char *what, int code) {
#ifdef _WIN32
    snprintf(msg, size, "%s: Winsock error %d", what, code);
#else
    snprintf(msg, size, "%s: [Errno %d] %s", what, code, strerror(code));
#endif
}

static uint32_t random_session(const void *salt) {
    uint32_t s = 0;
#ifndef _WIN32
    FILE *f = fopen("/dev/urandom", "rb");
    if (f) {
        if (fread(&s, sizeof s, 1, f) != 1) s = 0;
        fclose(f);
    }
#endif
    if (s == 0) { /* mix the clock and the instance address */
        double t = hil_monotonic();
        uint64_t bits;
        memcpy(&bits, &t, sizeof bits);
        bits ^= (uint64_t)(uintptr_t)salt * 0x9E3779B97F4A7C15ull;
        s = (uint32_t)(bits ^ (bits >> 32));
    }
    return s ? s : 1u;
}

static int resolve(const char *host, int port, struct sockaddr_in *out, char *msg, size_t size) {
    struct addrinfo hints, *res = NULL;
    int rc;
    memset(out, 0, sizeof *out);
    out->sin_family = AF_INET;
    out->sin_port = htons((unsigned short)port);
    if (inet_pton(AF_INET, host, &out->sin_addr) == 1) return 0;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    rc = getaddrinfo(host, NULL, &hints, &res);
    if (rc != 0 || res == NULL) {
        snprintf(msg, size, "cannot resolve the address %s (getaddrinfo error %d)", host, rc);
        return -1;
    }
    out->sin_addr = ((struct sockaddr_in *)(void *)res->ai_addr)->sin_addr;
    freeaddrinfo(res);
    return 0;
}

#ifdef _WIN32
static int winsock_started = 0;
#endif

int hil_link_open(HilLink *link, const char *address, int port, int local_port, double receive_timeout,
                  double retry_interval, uint32_t session, char *msg, size_t msg_size) {
    struct sockaddr_in remote, local;
    hil_socket_t s;
    int loopback = strcmp(address, "127.0.0.1") == 0 || strcmp(address, "localhost") == 0;
    memset(link, 0, sizeof *link);
    link->last_rtt = NAN;
    snprintf(link->host, sizeof link->host, "%s", address);
    link->port = port;
    link->receive_timeout = receive_timeout;
    link->retry_interval = retry_interval > 0 ? retry_interval : INFINITY;
    link->session = session ? session : random_session(link);
    if (!(receive_timeout > 0)) {
        snprintf(msg, msg_size, "receive_timeout must be > 0 s, got %g", receive_timeout);
        return -1;
    }
    if (port < 0 || port > 65535 || local_port < 0 || local_port > 65535) {
        snprintf(msg, msg_size, "port numbers must be 0..65535, got %d, %d", port, local_port);
        return -1;
    }
#ifdef _WIN32
    if (!winsock_started) {
        WSADATA wsa;
        if (WSAStartup(MAKEWORD(2, 2), &wsa) != 0) {
            snprintf(msg, msg_size, "WSAStartup failed");
            return -1;
        }
        winsock_started = 1; /* kept for the process: WSACleanup at unload is the system's */
    }
#endif
    if (resolve(loopback ? "127.0.0.1" : address, port, &remote, msg, msg_size)) return -1;
    s = socket(AF_INET, SOCK_DGRAM, IPPROTO_UDP);
#ifdef _WIN32
    if (s == INVALID_SOCKET) {
#else
    if (s < 0) {
#endif
        system_error(msg, msg_size, "socket", LAST_ERROR);
        return -1;
    }
    memset(&local, 0, sizeof local);
    local.sin_family = AF_INET;
    local.sin_port = htons((unsigned short)local_port);
    local.sin_addr.s_addr = htonl(loopback ? INADDR_LOOPBACK : INADDR_ANY);
    if (bind(s, (struct sockaddr *)&local, sizeof local) != 0) {
        system_error(msg, msg_size, "bind", LAST_ERROR);
        CLOSE_SOCKET(s);
        return -1;
    }
    if (connect(s, (struct sockaddr *)&remote, sizeof remote) != 0) {
        system_error(msg, msg_size, "connect", LAST_ERROR);
        CLOSE_SOCKET(s);
        return -1;
    }
#ifdef _WIN32
    {
        u_long on = 1;
        ioctlsocket(s, FIONBIO, &on);
    }
#else
    fcntl(s, F_SETFL, fcntl(s, F_GETFL, 0) | O_NONBLOCK);
#endif
    link->sock = s;
    link->is_open = 1;
    return 0;
}

int hil_link_set_key(HilLink *link, const unsigned char *key, size_t key_len) {
    if (key_len > sizeof link->key) return -1;
    if (key_len) memcpy(link->key, key, key_len);
    link->key_len = key_len;
    return 0;
}

#ifndef _WIN32
static const char *file_kind(mode_t mode) {
    if (S_ISDIR(mode)) return "a directory";
    if (S_ISFIFO(mode)) return "a FIFO (named pipe)";
    if (S_ISCHR(mode)) return "a character device";
    if (S_ISBLK(mode)) return "a block device";
    if (S_ISSOCK(mode)) return "a socket";
    return "not a regular file";
}
#endif

static int is_space(unsigned char c) { return c == ' ' || (c >= 9 && c <= 13); } /* bytes.strip() */

int hil_load_key(const char *path, unsigned char key[HIL_MAX_KEY_BYTES], size_t *key_len, char *msg,
                 size_t msg_size) {
    unsigned char buf[HIL_MAX_KEY_BYTES];
    size_t n, start = 0;
    FILE *f;
#ifndef _WIN32
    /* A regular file, checked before it is opened and opened without blocking: a FIFO, a
     * directory or a device named as the key file is refused at once, never waited on. */
    struct stat st;
    int fd;
    if (stat(path, &st) != 0) {
        snprintf(msg, msg_size, "HIL key file %s: %s", path, strerror(errno));
        return -1;
    }
    if (!S_ISREG(st.st_mode)) {
        snprintf(msg, msg_size, "HIL key file %s: %s, not a regular file", path, file_kind(st.st_mode));
        return -1;
    }
    fd = open(path, O_RDONLY | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) {
        snprintf(msg, msg_size, "HIL key file %s: %s", path, strerror(errno));
        return -1;
    }
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) { /* swapped since the stat */
        close(fd);
        snprintf(msg, msg_size, "HIL key file %s: not a regular file", path);
        return -1;
    }
    f = fdopen(fd, "rb");
    if (!f) close(fd);
#else
    f = fopen(path, "rb");
#endif
    if (!f) {
        snprintf(msg, msg_size, "HIL key file %s: %s", path, strerror(errno));
        return -1;
    }
    n = fread(buf, 1, sizeof buf, f);
    fclose(f);
#ifndef _WIN32
    if (st.st_mode & 077) { /* a key anyone can read is none */
        snprintf(msg, msg_size, "HIL key file %s: readable by others (mode %o); chmod 600 it", path,
                 (unsigned)(st.st_mode & 0777));
        return -1;
    }
#endif
    while (n > 0 && is_space(buf[n - 1])) n--;
    while (start < n && is_space(buf[start])) start++;
    n -= start;
    if (n < HIL_MIN_KEY_BYTES) {
        snprintf(msg, msg_size, "HIL key file %s: %lu bytes, at least %d needed", path, (unsigned long)n,
                 HIL_MIN_KEY_BYTES);
        return -1;
    }
    memcpy(key, buf + start, n);
    *key_len = n;
    return 0;
}

uint32_t hil_link_send(HilLink *link, double t, double u1, double u2, uint32_t flags) {
    unsigned char data[HIL_MAX_DATAGRAM];
    size_t n;
    HilCommand c;
    link->seq += 1;
    if (!link->is_open) return link->seq;
    c.session = link->session;
    c.seq = link->seq;
    c.t = t;
    c.u1 = u1;
    c.u2 = u2;
    c.flags = flags;
    n = hil_pack_command_key(&c, link->key_len ? link->key : NULL, link->key_len, data);
    if (send(link->sock, (const char *)data, (int)n, 0) < 0 && REFUSED(LAST_ERROR))
        link->refused += 1; /* ICMP from an earlier datagram: nothing listening */
    return link->seq;
}

/* The state if it answers this step's commands (sequence numbers first..awaited). */
static int accept_state(HilLink *link, const unsigned char *data, size_t n, uint32_t first, uint32_t awaited,
                        HilState *out) {
    HilState s;
    int reason = hil_parse_key(data, n, HIL_TYPE_STATE, link->key_len ? link->key : NULL, link->key_len, NULL, &s);
    if (reason == HIL_OK) {
        if (s.session != link->session) reason = HIL_SESSION;
        else if (s.seq == link->last_accepted) reason = HIL_DUPLICATE;
        else if (s.seq < link->last_accepted || s.seq > awaited) reason = HIL_OUT_OF_ORDER;
        else if (s.seq < first) reason = HIL_STALE; /* answers an earlier step's command */
    }
    if (reason != HIL_OK) {
        link->counters.rejected[reason] += 1;
        return 0;
    }
    link->last_accepted = s.seq;
    link->counters.accepted += 1;
    *out = s;
    return 1;
}

/* Wait until the socket is readable or `seconds` passed (the bounded receive). POSIX: poll, which
 * has no FD_SETSIZE limit on the descriptor's number (a busy host process may hold > 1024 files). */
static void wait_readable(HilLink *link, double seconds) {
#ifdef _WIN32
    fd_set set;
    struct timeval tv;
    if (seconds < 0) seconds = 0;
    tv.tv_sec = (long)seconds;
    tv.tv_usec = (long)((seconds - (double)tv.tv_sec) * 1e6);
    FD_ZERO(&set);
    FD_SET(link->sock, &set);
    select(0, &set, NULL, NULL, &tv); /* Winsock: a set of sockets, any handle value */
#else
    struct pollfd p;
    int ms = seconds > 0 ? (int)ceil(seconds * 1e3) : 0; /* never less than asked: the caller re-checks the clock */
    p.fd = link->sock;
    p.events = POLLIN;
    p.revents = 0;
    poll(&p, 1, ms);
#endif
}

int hil_link_exchange(HilLink *link, double t, double u1, double u2, uint32_t flags, int refused_is_lost,
                      HilState *state, char *msg, size_t msg_size) {
    double start = hil_monotonic(), now, next_retry, deadline = start + link->receive_timeout;
    unsigned long refused = link->refused;
    uint32_t first, awaited;
    unsigned char data[2048];
    if (!link->is_open) {
        snprintf(msg, msg_size, "the link is closed");
        return -1;
    }
    first = awaited = hil_link_send(link, t, u1, u2, flags);
    next_retry = start + link->retry_interval;
    for (;;) {
        if (refused_is_lost && link->refused > refused) {
            snprintf(msg, msg_size, "nothing listening at %s:%d any more (ICMP port unreachable %.1f ms after "
                     "sequence number %lu): the device program has stopped", link->host, link->port,
                     1e3 * (hil_monotonic() - start), (unsigned long)first);
            return -1;
        }
        now = hil_monotonic();
        if (now >= deadline) {
            char extra[96] = "";
            if (link->refused)
                snprintf(extra, sizeof extra, "; nothing listening there: %lu ICMP port unreachable", link->refused);
            snprintf(msg, msg_size, "no valid state from %s:%d within %g ms (last sequence number %lu%s)",
                     link->host, link->port, link->receive_timeout * 1e3, (unsigned long)awaited, extra);
            return -1;
        }
        if (now >= next_retry) {
            awaited = hil_link_send(link, t, u1, u2, flags | HIL_FLAG_RETRY);
            link->counters.retries += 1;
            next_retry = now + link->retry_interval;
            continue;
        }
        wait_readable(link, (deadline < next_retry ? deadline : next_retry) - now);
        for (;;) {
            int n = (int)recv(link->sock, (char *)data, sizeof data, 0);
            if (n < 0) {
                int e = LAST_ERROR;
                if (REFUSED(e)) link->refused += 1;
                break; /* would block (or an error the next round reports as silence) */
            }
            if (accept_state(link, data, (size_t)n, first, awaited, state)) {
                link->last_rtt = hil_monotonic() - start;
                return 0;
            }
        }
    }
}

void hil_link_send_final(HilLink *link, double t, uint32_t flags) {
    hil_link_send(link, t, 0.0, 0.0, HIL_FLAG_FINAL | flags);
}

void hil_link_close(HilLink *link) {
    if (link->is_open) CLOSE_SOCKET(link->sock);
    link->is_open = 0;
}

void hil_counters_text(const HilCounters *c, char *out, size_t size) {
    size_t used;
    int i;
    used = (size_t)snprintf(out, size, "accepted=%lu rejected=%lu retries=%lu", c->accepted,
                            hil_total_rejected(c), c->retries);
    for (i = 0; i < HIL_REASONS && used < size; i++)
        used += (size_t)snprintf(out + used, size - used, " rejected_%s=%lu", hil_reason_name(i), c->rejected[i]);
}
